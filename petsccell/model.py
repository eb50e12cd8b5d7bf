"""What a model is: declarations, a grid and a residual; no PETSc (docs/architecture.md).

The DAE core (``petsccell.dae.DAE``, or ``petsccell.arraycore.ArrayDAE`` over whole
arrays) joins a model with a layout of its grid and does everything else: assembly of the
residual and of its exact Jacobian, callbacks, FD check, field splits, algebraic and steady
solves.  Drivers use a model's observables.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .blocks import stress


@dataclass
class SteadyPhase:
    """What a steady solve in the model's moving frame needs (``Model.steady_phase``; used
    by ``petsccell.travelling``; docs/travelling.md).  All callables take a residual state
    ``U`` and return per-point contributions (summed by the core), already scaled.

    frame       the frame-velocity globals (V_x, V_y): unknowns of the steady state
    translation callable -> {"x": .., "y": ..}: the first moment about the frame origin; held
                at 0 in place of the frame rows (which a steady state satisfies already)
    rotation    the geometry's rotation generator: a callable (U, omega) -> the rate state of
                a rigid rotation at omega (``polar.RateState``); None: no rotation symmetry
    vectors     Cartesian vector fields (pairs) that rotate as vectors
    path        drift globals -> the frame component they follow (X_c' = V): held fixed
    invariants  global -> callable: a global whose row a steady state satisfies already
                (e.g. an area-rate multiplier) gets the row "this functional = its value in
                the start state" instead
    quiet       parameter values that make the problem autonomous (e.g. noise off)
    multipliers conserved functionals held with a multiplier (below)
    length      a length scale (the radius) for tolerances and shape measures
    """
    frame: tuple = ("V_x", "V_y")
    translation: object = None
    rotation: object = None
    vectors: tuple = ()
    path: dict = field(default_factory=dict)
    invariants: dict = field(default_factory=dict)
    quiet: dict = field(default_factory=dict)
    length: float = 1.0
    show: tuple = ()          # fields the shape figures of a branch show
    param: str = ""           # the parameter a wave guess is continued in (-cell_tw_guess eig)
    relax: float = 0.0        # the rate at which the frame rows let a translation decay (frame_relax)
    # conserved functionals without a global of their own: name -> (callable total
    # contributions, source field, callable mask of the source rows); a steady solve holds
    # the total at its start value with a multiplier q_<name> in the source rows (the area
    # of an incompressible cell: the edge rows sum to the divergence, one is redundant)
    multipliers: dict = field(default_factory=dict)
    # the shape modes of the geometry: n -> a callable of a state -> {"cos": .., "sin": ..},
    # per-point contributions whose sums are the (dimensionless, linear) Fourier coefficients
    # of the edge in angular mode n; a stationary non-circular state of mode n >= 2 is
    # parametrized by its cos coefficient and its rotation pinned by sin = 0 (-cell_tw_mode;
    # petsccell.travelling).  None: the geometry has none
    shape_mode: object = None


class Model:
    """Base class of the configurations (1-D fragments, 2-D cell).

    Subclasses set the declarations (class attributes or in ``__init__``) and implement
    ``grid``, ``residual``, ``initial_fields``, ``field_scales``, ``observables``; the rest
    has defaults."""

    name = ""
    FIELDS: tuple = ()
    GLOBALS: tuple = ()
    CONSERVED: tuple = ()
    OBSERVABLES: tuple = ()
    headline = ""
    solver_hint = None      # the -cell_solver configuration 'auto' means for this model (solvers.py)
    snes_rtol = 1e-10       # default relative tolerance of the time steps' Newton iterations (-snes_rtol wins)
    # what the model is built from and reads (the banner and -help list exactly these):
    # the row modules of petsccell.blocks (each with PARAMS and READINGS) and its own
    BLOCKS: tuple = ()
    PARAMS: tuple = ()
    READINGS: tuple = ()
    STRESS_READING = ""     # the reading whose stress scale applies (blocks.stress.physical)

    def __init__(self, P):
        # the layers a model may read (physics, grid, numerics: params.Params.for_model),
        # with the stress scale of its reading applied: the parameter set it computes with
        self.P = None if P is None else stress.physical(P.for_model(), self.STRESS_READING)

    @classmethod
    def declared_params(cls):
        """The parameters the model reads: its own and its blocks' (sorted, unique)."""
        names = set(cls.PARAMS)
        for b in cls.BLOCKS:
            names.update(getattr(b, "PARAMS", ()))
        return tuple(sorted(names))

    @classmethod
    def declared_readings(cls):
        """The readings of the paper the model depends on: its own and its blocks'."""
        names = set(cls.READINGS) | ({cls.STRESS_READING} if cls.STRESS_READING else set())
        for b in cls.BLOCKS:
            names.update(getattr(b, "READINGS", ()))
        return tuple(sorted(names))

    # ------------------------------------------------------------- required ----
    def grid(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def residual(self, t, U, Ud):  # pragma: no cover - abstract
        """(rows, grows): rows[field] over the owned points, grows[global] the per-point
        contributions to each global row (the core sums them)."""
        raise NotImplementedError

    def initial_fields(self):  # pragma: no cover - abstract
        """(fields, globals): natural-order arrays per field (its location's shape)."""
        raise NotImplementedError

    def field_scales(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def observables(self, f, g):  # pragma: no cover - abstract
        """Scalar observables (name -> float) of a state given as natural-order arrays."""
        raise NotImplementedError

    # ------------------------------------------------------------- defaults ----
    def conserved_quantities(self):
        return self.CONSERVED

    def steady_phase(self):
        """The declarations of a steady solve in the model's moving frame (``SteadyPhase``),
        or None: the model has no such steady mode (the 1-D models use ``steady=True``)."""
        return None

    def admissible(self, U):
        """True if the owned unknowns are admissible (a Newton trial state may be refused)."""
        return True

    def weights(self, U):
        """Quadrature weights of the owned points for integrals of cell fields."""
        raise NotImplementedError(f"{type(self).__name__} has no quadrature weights")

    def diagnostic_layout(self):
        return {}

    def diagnostics(self, f, g):
        return {}

    # The records between two time steps are evaluated together (``run.Simulation``): F
    # maps a field to its n records stacked on a first axis, G a global to its n values.
    # A model whose observables and diagnostics broadcast over such a leading axis says so
    # (``batch_records = True``) and they are called once; else once per record.
    batch_records = False

    def records_batch(self, F, G, n):
        """(observables, diagnostics) of n records: name -> array with the records on the
        first axis (the diagnostics' per-record shapes as in ``diagnostics``)."""
        if self.batch_records:
            obs = self.observables_batch(F, G)
            diag = self.diagnostics(F, G)
            return ({k: np.broadcast_to(np.asarray(v, dtype=float), (n,)) for k, v in obs.items()},
                    {k: (np.full(n, float(v)) if np.ndim(v) == 0 else v) for k, v in diag.items()})
        obs, diag = {}, {}
        for i in range(n):
            fi = {k: a[i] for k, a in F.items()}
            gi = {k: float(a[i]) for k, a in G.items()}
            for k, v in self.observables(fi, gi).items():
                obs.setdefault(k, []).append(v)
            for k, v in self.diagnostics(fi, gi).items():
                diag.setdefault(k, []).append(v)
        return ({k: np.asarray(v, dtype=float) for k, v in obs.items()},
                {k: np.asarray(v) for k, v in diag.items()})

    def observables_batch(self, F, G):
        """The observables of stacked records (only with ``batch_records``)."""
        raise NotImplementedError

    def coordinates(self):
        return {}

    def breakpoints(self):
        return []

    def at_breakpoint(self, t, f, g):
        """State change at a protocol switch time t: (f, g, message) or None."""
        return None

    # when the driver calls stop_reason: at every record ("record") or after every
    # accepted time step ("step": for checks a step can cross between records)
    stop_check = "record"

    def stop_reason(self, t, f, g):
        """One line if the run must stop at this record (e.g. the 2-D map about to lose its
        star shape), else None.  Checked by the driver at every record (and after every
        step if ``stop_check == "step"``)."""
        return None

    def summary(self):
        """One line for the run's banner: the configuration, grid and key parameters."""
        return f"grid {' x '.join(map(str, self.grid().shape))}"

    def indicators(self, f, g):
        """Further scalar indicators for sweep tables (default: none)."""
        return {}

    def with_params(self, P):
        """The same configuration with another parameter set."""
        return type(self)(P)

    def observable_names(self):
        return [o.name for o in self.OBSERVABLES]
