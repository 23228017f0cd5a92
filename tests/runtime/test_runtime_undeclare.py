"""undeclare_all on a real zenoh session on loopback (multicast off): every entity goes, whichever are already gone."""

from __future__ import annotations

import contextlib
import threading

import pytest
import zenoh
from support import free_endpoint, wait_until

from protocol.session import make_config, open_session
from runtime.undeclare import undeclare_all


def test_every_entity_is_undeclared_the_ones_gone_or_still_borrowed_passed_over() -> None:
    with open_session(make_config("controller", listen=[free_endpoint()], connect=[])) as session:
        gone = session.declare_publisher("t/gone")
        gone.undeclare()  # undeclaring it again raises zenoh.ZError
        blocked = session.declare_subscriber("t/blocked", zenoh.handlers.RingChannel(4))
        reading = threading.Event()

        def read() -> None:
            reading.set()
            with contextlib.suppress(zenoh.ZError):
                blocked.recv()  # borrows the subscriber until the session closes (RuntimeError on undeclare)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        assert reading.wait(5.0)
        subscriber = session.declare_subscriber("t/sub", zenoh.handlers.RingChannel(4))
        queryable = session.declare_queryable("t/q", zenoh.handlers.RingChannel(4))
        token = session.liveliness().declare_token("t/alive")
        watcher = session.liveliness().declare_subscriber("t/alive", zenoh.handlers.RingChannel(4), history=True)
        assert wait_until(lambda: watcher.try_recv() is not None)
        undeclare_all([gone, blocked, subscriber, queryable, token])
        assert wait_until(lambda: (sample := watcher.try_recv()) is not None and sample.kind == zenoh.SampleKind.DELETE)
        for entity in (subscriber, queryable):
            with pytest.raises(zenoh.ZError):  # undeclared already
                entity.undeclare()
        watcher.undeclare()
    reader.join(timeout=5.0)
    assert not reader.is_alive()
