"""The propeller model's checks against its data: what `hil-bench model-report` writes to propeller_checks.csv and .png.

Four checks of the table ``client_plant.propeller`` looks up (``client_plant._propeller_build``):

- **sets**: at the pitches of the measured sets the table holds (P/D 0.5, 0.8, 1.0, 1.2, 1.4)
  the model is the set, within 2 % of each curve's range over the circle (the table's 1 deg
  steps); the P/D 0.6 set, left out of the table as an outlier (``client_plant._propeller_data``),
  within 5 %;
- **leave one out**: each set of the table predicted at bollard by the table without it,
  within 5 %: the cubic through the others, or at either end extended from the nearest set
  (downward as the table extends below P/D 0.5, upward as it never does on a hub that stops at
  1.4);
- **B-series**: the first quadrant at P/D 0.5 ... 1.0 against the Wageningen polynomials,
  within 10 % of the polynomial's bollard value (J from 0 to 0.85 P/D). The polynomials and the
  sets are of fixed-pitch propellers built to each pitch, while the model is the design blade
  turned about its spindle: a CPP's characteristics differ from those of FPPs at reduced pitch,
  which is why MARIN measured the C-series (Dang, Brouwer, Bosman & Pouw, "Quasi-steady
  two-quadrant open water tests for the Wageningen propeller C- and D-series", 29th Symposium
  on Naval Hydrodynamics, 2012). The series came out of a joint-industry project, and its open
  papers show only the C4-40, as an example (Dang, van den Boom & Ligtelijn, FAST 2013), with
  no table in this project's data; the blade-element model's estimate of the difference is in
  ``client_plant._propeller_build``;
- **astern**: full astern bollard thrust below full ahead's at equal power (``CT* / CQ*^(2/3)``).

A check that fails is reported as failing, with the number: the model is not tuned to pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from client_plant._propeller_build import TABLE_SETS, fourier_open_water, pitch_angle_of, table_rows
from client_plant._propeller_data import B4_70_PD06
from client_plant.propeller import PropellerParams, b_series_kt_kq, kt_kq, open_water_curves

__all__ = ["CHECK_HEADER", "PropellerCheck", "b_series_curves", "leave_one_out_curves", "left_out", "propeller_checks", "set_curves"]

CHECK_HEADER = ["check", "quantity", "model", "reference", "error_pct", "bound_pct", "holds"]

_B_SERIES_PITCHES = (0.5, 0.6, 0.8, 1.0)
_BOLLARD = np.zeros(1)


@dataclass(frozen=True)
class PropellerCheck:
    """One row of propeller_checks.csv: a quantity of the model against its reference, the error and its bound (%)."""

    check: str
    quantity: str
    model: float
    reference: float
    error_pct: float
    bound_pct: float

    @property
    def holds(self) -> bool:
        """Within its bound."""
        return abs(self.error_pct) <= self.bound_pct

    def row(self) -> list[object]:
        """The CSV row, in CHECK_HEADER's order."""
        return [self.check, self.quantity, self.model, self.reference, self.error_pct, self.bound_pct, self.holds]


def _relative(model: float, reference: float, bound: float, check: str, quantity: str) -> PropellerCheck:
    return PropellerCheck(check, quantity, model, reference, 100.0 * (model / reference - 1.0), bound)


def _sets(prop: PropellerParams) -> list[PropellerCheck]:
    beta = np.linspace(-np.pi, np.pi, 1441)
    checks = []
    for data in (*TABLE_SETS, B4_70_PD06):
        model = open_water_curves(beta, data.pitch_ratio, prop)
        kept = "" if data in TABLE_SETS else " (not in the table)"
        for name, m, ref in zip(("CT*", "CQ*"), model, fourier_open_water(beta, data)):
            worst = float(np.max(np.abs(m - ref)))
            checks.append(PropellerCheck(
                "sets", f"P/D {data.pitch_ratio:g}{kept}: largest |model - set| of {name} over the circle, % of its range",
                worst, float(np.ptp(ref)), 100.0 * worst / float(np.ptp(ref)), 2.0 if kept == "" else 5.0,
            ))
    return checks


def left_out(k: int, beta: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(CT*, CQ*) at beta (rad), shape (len(beta), 2), of set ``TABLE_SETS[k]`` as the table would give it without that set.

    The table's own rule (``table_rows``) on the other sets: between them their cubic, beyond
    them the extension from the nearest; for the blade built to the set's pitch.
    """
    target = TABLE_SETS[k]
    others = TABLE_SETS[:k] + TABLE_SETS[k + 1:]
    return table_rows(beta, np.array([pitch_angle_of(target.pitch_ratio)]), target.pitch_ratio, others)[0]


def _how(k: int) -> str:
    if 0 < k < len(TABLE_SETS) - 1:
        return "interpolated between the others"
    return f"extended from P/D {(TABLE_SETS[1] if k == 0 else TABLE_SETS[-2]).pitch_ratio:g}"


def _leave_one_out() -> list[PropellerCheck]:
    checks = []
    for k, target in enumerate(TABLE_SETS):
        ct, cq = left_out(k, _BOLLARD)[0]
        ref_ct, ref_cq = (float(v[0]) for v in fourier_open_water(_BOLLARD, target))
        label = f"P/D {target.pitch_ratio:g} without its set ({_how(k)}), bollard"
        checks.append(_relative(float(ct), ref_ct, 5.0, "leave one out", f"{label} CT*"))
        checks.append(_relative(float(cq), ref_cq, 5.0, "leave one out", f"{label} CQ*"))
    return checks


def _b_series(prop: PropellerParams, blades: int, area_ratio: float) -> list[PropellerCheck]:
    checks = []
    for pitch in _B_SERIES_PITCHES:
        j = np.linspace(0.0, 0.85 * pitch, 18)
        model = kt_kq(j, pitch, prop)
        for name, m, ref in zip(("KT", "KQ"), model, b_series_kt_kq(j, pitch, area_ratio, blades)):
            k = int(np.argmax(np.abs(m - ref)))
            checks.append(PropellerCheck(
                "B-series", f"P/D {pitch:g}: {name} at J {j[k]:.2f}, error % of the polynomial's bollard value",
                float(m[k]), float(ref[k]), 100.0 * float(m[k] - ref[k]) / float(ref[0]), 10.0,
            ))
    return checks


def _astern(prop: PropellerParams) -> list[PropellerCheck]:
    (ct_a, cq_a), (ct_h, cq_h) = (open_water_curves(_BOLLARD, p, prop) for p in (prop.pitch_ratio_min, prop.pitch_ratio_max))
    astern = float(-ct_a[0] / cq_a[0] ** (2.0 / 3.0))
    ahead = float(ct_h[0] / cq_h[0] ** (2.0 / 3.0))
    return [PropellerCheck(
        "astern", f"bollard thrust at equal power, P/D {prop.pitch_ratio_min:g} over P/D {prop.pitch_ratio_max:g}"
        " (0: must be below ahead)", astern / ahead, 1.0, max(100.0 * (astern / ahead - 1.0), 0.0), 0.0,
    )]


def propeller_checks(prop: PropellerParams, blades: int, area_ratio: float) -> list[PropellerCheck]:
    """Every check of the module doc, in order."""
    return [*_sets(prop), *_leave_one_out(), *_b_series(prop, blades, area_ratio), *_astern(prop)]


def set_curves(beta: npt.NDArray[np.float64], prop: PropellerParams) -> dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]:
    """CT* over beta (rad) of each measured set and of the model at its pitch, for the figure."""
    return {
        f"P/D {d.pitch_ratio:g}": (fourier_open_water(beta, d)[0], open_water_curves(beta, d.pitch_ratio, prop)[0])
        for d in (*TABLE_SETS, B4_70_PD06)
    }


def leave_one_out_curves(beta: npt.NDArray[np.float64]) -> dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]:
    """CT* over beta (rad) of each set of the table and of the table without it (``left_out``), for the figure."""
    return {f"P/D {d.pitch_ratio:g}": (fourier_open_water(beta, d)[0], left_out(k, beta)[:, 0]) for k, d in enumerate(TABLE_SETS)}


def b_series_curves(prop: PropellerParams, blades: int, area_ratio: float) -> dict[float, tuple[npt.NDArray[np.float64], ...]]:
    """(J, KT model, KT B-series, KQ model, KQ B-series) per checked pitch, for the figure."""
    out = {}
    for pitch in _B_SERIES_PITCHES:
        j = np.linspace(0.0, 0.95 * pitch + 0.1, 40)
        kt, kq = kt_kq(j, pitch, prop)
        kt_b, kq_b = b_series_kt_kq(j, pitch, area_ratio, blades)
        out[pitch] = (j, kt, kt_b, kq, kq_b)
    return out
