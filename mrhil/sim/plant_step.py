"""The plant's physics one period at a time, fast: for the rig's plant nodes (mrhil/rig/plant.py).

The readable references stay :meth:`mrhil.models.full_car.FullCar.step` (the 7-DOF car of
Eq. (19) on four corners) and :meth:`mrhil.models.quarter_car.QuarterCar.step` (Eqs. 19-22).
Two fast twins of each, chosen by the HIL file's ``plant.engine``:

* ``c``: ``fc_step`` / ``qc_step`` of ``mrhil/sim/sim_core.c`` (the plant code of the offline C
  loops ``fc_run`` / ``qc_run``, shared), called through ctypes on a context built once (the
  matrices, the road, the record buffer, the state): no allocation per call. The full car's
  two matrix products are plain C loops where the reference uses numpy's BLAS (another
  summation order): equal to the reference to 1e-9 (tests/test_plant_engines.py); the quarter
  car is scalar arithmetic in the reference's order (bit-equal in practice, tested to 1e-9).
* ``python``: the flat twins of mrhil/sim/full_fast.py and quarter_fast.py, one period at a
  time (the same numpy products and the damper solve of ``FlatForceSolver`` for the full car,
  the scalar step inline for the quarter car): bit-equal to the reference.

``auto`` (the default) is ``c`` where the C library builds, else ``python``; ``reference`` keeps
the readable models. Neither twin covers the adiabatic air spring (Eqs. 12-18): ``auto`` then
takes the reference; ``c`` or ``python`` named explicitly is refused with the fix.

Each step writes one record row and returns it as a list: the full car's row is (heave, pitch,
roll accelerations, then per corner FL FR RL RR the nine values of the rig's corner record:
body acc, wheel acc, stroke, stroke rate, tire load, damper force, command, coil current,
road); the quarter car's is the nine values of its corner.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from mrhil.errors import ConfigError
from mrhil.models.damper_solve import solve_corner
from mrhil.models.full_car import FullCar
from mrhil.models.quarter_car import QuarterCar
from mrhil.service.stats import touched_zeros
from mrhil.sim.full_fast import FlatForceSolver

ENGINES = ("auto", "c", "python", "reference")
FULL_ROW = 3 + 4 * 9


def _c_library(engine: str):
    """The loaded C library, or None where ``auto`` cannot build it (``c``: the error)."""
    from mrhil.sim import csim
    try:
        return csim.load()
    except (ConfigError, OSError):
        if engine == "c":
            raise
        return None


def resolve(engine: str, air_spring: bool) -> str:
    """The engine that runs: ``auto`` -> ``c`` (or ``python`` without a C compiler), and
    ``reference`` for the air spring; an explicit fast engine the plant has no twin for is
    refused in one line."""
    if engine not in ENGINES:
        raise ConfigError(f"plant.engine {engine!r} is not one of {', '.join(ENGINES)}")
    if air_spring:
        if engine in ("c", "python"):
            raise ConfigError(f"plant.engine: {engine} has no step for the adiabatic air spring "
                              "(vehicle.spring_model: adiabatic); use plant.engine: auto or "
                              "reference")
        return "reference"
    if engine == "auto":
        return "c" if _c_library("auto") is not None else "python"
    if engine == "c":
        _c_library("c")
    return engine


class FullStepPython:
    """``FullCar.step`` (no air springs, no actuator forces), flat; ``road`` (n + 1 x 4)."""

    def __init__(self, car: FullCar, road: np.ndarray):
        if car.air_springs is not None:
            raise ConfigError("the full car's fast step has no air springs")
        self.road = [[float(v) for v in row] for row in road]
        self.u = car._u.copy()
        self.w1, self.w2 = car._w1, car._w2
        self.mr = car._solver is not None
        self.c0 = car.c0
        if self.mr:
            d = car.damper
            self.solver = FlatForceSolver(car.gz, d, car._solver.tolerance_n)
            self.f0 = d.f0
        self.alpha = car.coils[0].alpha
        self.coil = [0.0, 0.0, 0.0, 0.0]
        self.rows: list[list[float]] = []

    def step(self, k: int, c0: float, c1: float, c2: float, c3: float) -> list[float]:
        u = self.u
        r = self.road[k + 1]
        u[14:18] = u[18:22]
        u[18:22] = r
        v = self.w1 @ u
        if self.mr:
            a = self.alpha
            cl = self.coil
            i0 = cl[0] + a * (c0 - cl[0])
            i1 = cl[1] + a * (c1 - cl[1])
            i2 = cl[2] + a * (c2 - cl[2])
            i3 = cl[3] + a * (c3 - cl[3])
            self.coil = [i0, i1, i2, i3]
            z = v[37:41].tolist()
            f = self.solver.solve(z[0], z[1], z[2], z[3], i0, i1, i2, i3)
            res = (v[:37] + self.w2 @ f).tolist()
            f0 = self.f0
            d0, d1, d2, d3 = f0 - f[0], f0 - f[1], f0 - f[2], f0 - f[3]
        else:
            i0 = i1 = i2 = i3 = 0.0
            res = v[:37].tolist()
            c = self.c0
            d0, d1, d2, d3 = (c[0] * res[26], c[1] * res[27], c[2] * res[28], c[3] * res[29])
        u[:14] = res[:14]
        row = [res[34], res[35], res[36],
               res[14], res[18], res[22], res[26], res[30], d0, c0, i0, r[0],
               res[15], res[19], res[23], res[27], res[31], d1, c1, i1, r[1],
               res[16], res[20], res[24], res[28], res[32], d2, c2, i2, r[2],
               res[17], res[21], res[25], res[29], res[33], d3, c3, i3, r[3]]
        self.rows.append(row)
        return row

    def record(self) -> np.ndarray:
        return np.array(self.rows).reshape(len(self.rows), FULL_ROW)


class FullStepC:
    """``FullCar.step`` in C (``fc_step``); the record is written into ``rec`` by C."""

    def __init__(self, car: FullCar, road: np.ndarray):
        if car.air_springs is not None:
            raise ConfigError("the full car's fast step has no air springs")
        from mrhil.sim import csim
        lib = csim.load()
        mr = car._solver is not None
        d = car.damper
        sp = [d.a2, d.m1, d.n1, d.m2, d.n2, car._solver.tolerance_n] if mr else [0.0] * 6
        sp += [car.coils[0].alpha, d.f0 if mr else 0.0, 1.0 if mr else 0.0, *car.c0]
        # everything C points at is kept here
        self._sp = np.array(sp, dtype=float)
        self._w1 = np.ascontiguousarray(car._w1, dtype=float)
        self._w2 = np.ascontiguousarray(car._w2, dtype=float)
        self._g = np.ascontiguousarray(car.gz, dtype=float)
        self._road = np.ascontiguousarray(road, dtype=float)
        n = len(road) - 1
        self.rec = touched_zeros((n, FULL_ROW))      # filled in the loop: no page faults there
        self._ctx = ctypes.create_string_buffer(lib.fc_ctx_size())
        self._ctx_p = ctypes.addressof(self._ctx)
        u0 = np.ascontiguousarray(car._u, dtype=float)
        lib.fc_init(self._ctx_p, self._w1.ctypes.data, self._w2.ctypes.data, self._g.ctypes.data,
                    self._sp.ctypes.data, self._road.ctypes.data, self.rec.ctypes.data,
                    u0.ctypes.data)
        self._fn = lib.fc_step
        self._rows = list(self.rec)      # row views, made once
        self.done = 0

    def step(self, k: int, c0: float, c1: float, c2: float, c3: float) -> list[float]:
        self._fn(self._ctx_p, k, c0, c1, c2, c3)
        self.done = k + 1
        return self._rows[k].tolist()

    def record(self) -> np.ndarray:
        return self.rec[:self.done].copy()


class QuarterStepPython:
    """``QuarterCar.step`` with the linear spring, flat (the plant part of
    ``mrhil.sim.quarter_fast.loop``); ``road`` (n + 1)."""

    def __init__(self, plant: QuarterCar, road):
        if plant.air_spring is not None:
            raise ConfigError("the quarter car's fast step has no air spring")
        self.road = [float(v) for v in road]
        self.p = [list(row) for row in plant._phi]
        self.gr0, self.gr1, self.gf = list(plant._gr0), list(plant._gr1), list(plant._gf)
        self.k, self.k_t, self.c0 = plant.k, plant.k_t, plant.c0
        self.m_b, self.m_w = plant.m_b, plant.m_w
        d = plant.damper
        self.mr = d is not None
        if d is not None:
            g0, g1, g2, g3 = self.gf
            self.kk, self.dm1, self.dn1, self.dm2, self.dn2 = d.k, d.m1, d.n1, d.m2, d.n2
            self.a2, self.f0 = d.a2, d.f0
            self.gz = (g2 - g3) + d.k * (g0 - g1)
        self.alpha = plant.coil.alpha
        self.x = [0.0, 0.0, 0.0, 0.0]
        self.coil = 0.0
        self.r0 = self.road[0]
        self.rows: list[list[float]] = []

    def step(self, k: int, cmd: float) -> list[float]:
        (p00, p01, p02, p03), (p10, p11, p12, p13), (p20, p21, p22, p23), \
            (p30, p31, p32, p33) = self.p
        a0, a1_, a2_, a3_ = self.gr0
        b0, b1, b2, b3 = self.gr1
        g0, g1, g2, g3 = self.gf
        x0, x1, x2, x3 = self.x
        r0, r1 = self.r0, self.road[k + 1]
        f0_ = p00 * x0 + p01 * x1 + p02 * x2 + p03 * x3 + a0 * r0 + b0 * r1
        f1_ = p10 * x0 + p11 * x1 + p12 * x2 + p13 * x3 + a1_ * r0 + b1 * r1
        f2_ = p20 * x0 + p21 * x1 + p22 * x2 + p23 * x3 + a2_ * r0 + b2 * r1
        f3_ = p30 * x0 + p31 * x1 + p32 * x2 + p33 * x3 + a3_ * r0 + b3 * r1
        if self.mr:
            coil = self.coil = self.coil + self.alpha * (cmd - self.coil)
            z_free = (f2_ - f3_) + self.kk * (f0_ - f1_)
            a1 = self.dm1 * coil + self.dn1
            a3 = self.dm2 * coil + self.dn2
            gz, da2 = self.gz, self.a2
            c = 1.0 + gz * a3
            bb = gz * a1
            lo = (z_free - bb) / c
            hi = (z_free + bb) / c
            if da2 * lo > 9.0:
                z = lo
            elif da2 * hi < -9.0:
                z = hi
            else:
                z = solve_corner(z_free, gz, a1, da2, a3, math.nan)
            f = -(a1 * math.tanh(da2 * z) + a3 * z)
            cur = coil
        else:
            f = 0.0
            cur = 0.0
        x0 = f0_ + g0 * f
        x1 = f1_ + g1 * f
        x2 = f2_ + g2 * f
        x3 = f3_ + g3 * f
        self.x = [x0, x1, x2, x3]
        self.r0 = r1
        stroke = x0 - x1
        v_s = x2 - x3
        spring = self.k * stroke
        tire = self.k_t * (x1 - r1)
        passive = self.c0 * v_s
        acc_b = (-spring - passive + f) / self.m_b
        acc_w = (spring + passive - tire - f) / self.m_w
        row = [acc_b, acc_w, stroke, v_s, tire, (-f + self.f0) if self.mr else passive, cmd,
               cur, r1]
        self.rows.append(row)
        return row

    def record(self) -> np.ndarray:
        return np.array(self.rows).reshape(len(self.rows), 9)


class QuarterStepC:
    """``QuarterCar.step`` with the linear spring in C (``qc_step``)."""

    def __init__(self, plant: QuarterCar, road):
        if plant.air_spring is not None:
            raise ConfigError("the quarter car's fast step has no air spring")
        from mrhil.sim import csim
        lib = csim.load()
        d = plant.damper
        dvals = [d.k, d.m1, d.n1, d.m2, d.n2, d.a2, d.f0] if d is not None else [0.0] * 7
        self._qp = np.array([v for row in plant._phi for v in row] + list(plant._gr0)
                            + list(plant._gr1) + list(plant._gf)
                            + [plant.k, plant.k_t, plant.c0, plant.m_b, plant.m_w,
                               1.0 if d is not None else 0.0] + dvals
                            + [plant.coil.alpha, 0.0, 0.0], dtype=float)
        self._road = np.ascontiguousarray(road, dtype=float)
        self.rec = touched_zeros((len(self._road) - 1, 9))
        self._ctx = ctypes.create_string_buffer(lib.qc_ctx_size())
        self._ctx_p = ctypes.addressof(self._ctx)
        lib.qc_init(self._ctx_p, self._qp.ctypes.data, self._road.ctypes.data,
                    self.rec.ctypes.data)
        self._fn = lib.qc_step
        self._rows = list(self.rec)
        self.done = 0

    def step(self, k: int, cmd: float) -> list[float]:
        self._fn(self._ctx_p, k, cmd)
        self.done = k + 1
        return self._rows[k].tolist()

    def record(self) -> np.ndarray:
        return self.rec[:self.done].copy()


def full_step(car: FullCar, road: np.ndarray, engine: str):
    """The full car's step for a resolved ``engine`` (``c`` or ``python``)."""
    return (FullStepC if engine == "c" else FullStepPython)(car, road)


def quarter_step(plant: QuarterCar, road, engine: str):
    """The quarter car's step for a resolved ``engine`` (``c`` or ``python``)."""
    return (QuarterStepC if engine == "c" else QuarterStepPython)(plant, road)
