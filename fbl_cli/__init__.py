"""fbl: dynamic modelling and control studies of flexible-link planar mechanisms.

The Python API (``fbl_cli.api``), the same as the ``fbl`` commands::

    import fbl_cli
    study = fbl_cli.load_study("studies/thesis.yaml")
    fbl_cli.simulate(study).to_frame()          # fbl simulate
    fbl_cli.modes(study, angle=0.8).to_frame()  # fbl modes
    fbl_cli.run_sweep(study).to_frame()         # fbl sweep (in memory)
    fbl_cli.run_control(study).to_frame()       # fbl control
    fbl_cli.report(["results/thesis"])          # fbl report

Importing ``fbl_cli`` is cheap and changes nothing global: the API loads on first use.
"""

__version__ = "0.1.0"

_API = ("ControlResult", "ForwardDynamicsResult", "InverseDynamicsResult", "ModalResult", "Study", "SweepResult",
        "load_study", "modes", "report", "run_control", "run_sweep", "simulate", "study_reference")
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    # PEP 562: the API (numpy, scipy, the model) loads when first asked for, so `fbl --version` stays fast
    if name in _API:
        from fbl_cli import api

        return getattr(api, name)
    raise AttributeError(f"module 'fbl_cli' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
