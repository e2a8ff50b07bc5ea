"""The integration settings of a run, in one value: what the study's ``integrator:`` block says.

Every command builds its integrator from one ``SolverOptions`` (``SolverOptions.of(study.integrator)``),
the closed loop included, so that a setting in the study (rho_inf, Newton's tolerance and iteration
limit, adaptive stepping) reaches every run instead of a default in one of them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace


@dataclass(frozen=True)
class SolverOptions:
    """Generalized-alpha settings (``GeneralizedAlpha`` documents each) and the output sampling.

    ``step`` is the fixed step (the first step when ``adaptive``) [s]; ``output_step`` records the
    first step at or after each multiple of it (None: every step). A sampled controller's run
    records at its samples instead (``simulate``). ``compiled`` (not a study setting): the whole
    Newton iteration in one compiled call when numba is there; False runs the numpy reference
    iteration (the tests and ``benchmarks/simulate.py`` compare the two).
    """

    step: float
    rho_inf: float = 0.6
    newton_tol: float = 1e-9
    max_iterations: int = 12
    adaptive: bool = False
    rtol: float = 1e-4
    atol: float = 1e-7
    output_step: float | None = None
    compiled: bool = True

    @classmethod
    def of(cls, integrator) -> "SolverOptions":
        """The options of a study's ``integrator:`` block (any object with its field names;
        ``max_newton_iterations`` is this class's ``max_iterations``)."""
        names = {f.name: f.name for f in fields(cls) if f.name != "compiled"} | {
            "max_iterations": "max_newton_iterations"}
        return cls(**{mine: getattr(integrator, theirs) for mine, theirs in names.items()})

    def with_(self, **changes) -> "SolverOptions":
        """A copy with the given fields changed (None values are left as they are)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def solver_settings(self) -> dict:
        """The keyword arguments of ``GeneralizedAlpha`` (all but the step and the output)."""
        return {"rho_inf": self.rho_inf, "newton_tol": self.newton_tol, "max_iterations": self.max_iterations,
                "adaptive": self.adaptive, "rtol": self.rtol, "atol": self.atol, "compiled": self.compiled}
