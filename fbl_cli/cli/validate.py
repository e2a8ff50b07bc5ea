"""`fbl validate`: check a study file and print the model it resolves to."""

from __future__ import annotations

import sys

import click

from fbl_cli.cli.common import EXIT_FAILED, _closed, _reference, _refuse, _study, generic_pattern, pattern_option


@click.command()
@click.argument("study", type=click.Path(dir_okay=False))
@pattern_option
@click.option("--max-configurations", type=click.IntRange(min=1), default=None, metavar="N",
              help="The largest sweep the study's `sweep:` block may define, as `fbl sweep --max-configurations`.")
def validate(study, pattern, max_configurations):
    """Check a study file and print the resolved model, or the errors.

    Prints the bodies, coordinates and masses the file resolves to, the size of its sweep and its
    controllers, and with the motor held at the reference's start angle the first natural frequencies
    (oscillatory modes) and whether the pose is stable, with its unstable poles. The `sweep:` and
    `control:` blocks are checked as `fbl sweep` and `fbl control` check them before running. Exit 2
    if the study is refused (one line naming the field; redundant joints are named with the real
    degrees of freedom), 1 if the trim fails.
    """
    from fbl_cli.control.checks import ControlError, check_control
    from fbl_cli.dynamics.modes import run_modes
    from fbl_cli.mechanism import build
    from fbl_cli.multibody import UnknownSensorError
    from fbl_cli.output.study_text import controller_lines
    from fbl_cli.sweep.grid import SweepError
    from fbl_cli.sweep.size import MAX_CONFIGURATIONS, check_grid

    st = _study(study, pattern)
    ref = _reference(st, study)
    _closed(st, pattern, study, ref)
    sweep_size = None
    if st.links is not None:  # the sweep and control blocks, as `fbl sweep` and `fbl control` check them
        try:
            sweep_size = check_grid(st, max_configurations or MAX_CONFIGURATIONS)
            check_control(st)  # the study's own pattern, which `fbl control` runs without -p
        except (SweepError, ControlError, UnknownSensorError) as exc:
            _refuse(f"{study}: {exc}")
    else:  # a generic study's control block, as `fbl control` refuses it before running
        try:
            check_control(generic_pattern(st, pattern))
        except ControlError as exc:
            _refuse(f"{study}: {exc}")
    # validate never integrates: its trims and modes in numpy alone cost less than starting numba and importing scipy
    res = run_modes(st, pattern, ref.start, count=None, compiled=False) if st.links is not None else None
    # the model the modes were taken of (the same bodies and joints: only its motor's ramp differs), else built here
    built = res.built if res is not None and res.built is not None else build(st, pattern, reference=ref)
    m = built.model
    click.echo(f"study {st.name!r} ({study}): valid")
    if st.links is not None:
        click.echo(f"pattern {built.pattern}")
        for name in ("a", "b", "c", "r", "r1"):
            link = getattr(st.links, name)
            chains = [built.links[k] for k in ((name,) if name != "r1" else ("r1a", "r1b"))]
            pieces = sum(len(c.bodies) for c in chains)
            ei = link.flexural_rigidity()
            click.echo(f"  link {name:<2}: length {link.length:.6g} m, mass {link.link_mass():.6g} kg, "
                       f"EI {ei:.4g} N m^2, {pieces} bod{'y' if pieces == 1 else 'ies'}")
    click.echo(f"bodies {m.n_bodies}, coordinates {m.n_coordinates}, constraints {m.n_constraints}, "
               f"degrees of freedom with the motor held {m.n_coordinates - m.n_constraints}")
    click.echo(f"moving mass {built.moving_mass:.6g} kg (links and pin hardware)")
    if sweep_size is not None:
        configs, points = sweep_size
        control = st.control
        click.echo(f"sweep: {configs:,} configuration{'s' if configs != 1 else ''} ({configs // points} patterns x "
                   f"{points:,} grid point{'s' if points != 1 else ''}); control: {len(control.controllers)} "
                   f"controller{'s' if len(control.controllers) != 1 else ''} ("
                   f"{', '.join(c.name for c in control.controllers)}), {len(control.steps)} "
                   f"step{'s' if len(control.steps) != 1 else ''} over {control.duration:g} s")
        for line in controller_lines(st):
            click.echo(f"  {line}")
    if res is not None:
        if res.success:
            f = ", ".join(f"{x:.1f}" for x in res.modes.oscillatory_frequencies()[:3])
            click.echo(f"first natural frequencies at q = {ref.start:.4g} rad (motor held): "
                       + (f"{f} Hz" if f else "none (no oscillatory mode: every pole is real)"))
            click.echo(f"stability at q = {ref.start:.4g} rad (motor held): {res.modes.stability_message}")
        else:  # the study is valid, but its modes could not be computed: a failed computation
            click.echo(f"error: natural frequencies at q = {ref.start:.4g} rad: trim failed: {res.message}", err=True)
            sys.exit(EXIT_FAILED)
        _discretisation_lines(st, pattern, ref, res)


def _discretisation_lines(st, pattern, ref, res):
    """The first frequencies of the flexible links as LPM units and as finite elements, at home and target.

    ``res``: the study's own modes at home (``run_modes`` at the reference's start), reused for the
    discretisation the study already has; each target's trim starts from its model's home equilibrium.
    """
    from fbl_cli.dynamics.modes import run_modes
    from fbl_cli.dynamics.study_facts import summarise_modes, target_angle
    from fbl_cli.mechanism.fe import with_link_model
    from fbl_cli.schema import LINK_NAMES, flexible_links

    flex = [n for n, f in flexible_links(pattern or st.pattern).items() if f]
    if not flex:
        return
    click.echo("first natural frequencies by discretisation of the flexible links (motor held):")
    for model, count in (("lpm", "lpm_units"), ("fe", "elements")):
        sizes = ", ".join(f"{n} {getattr(getattr(st.links, n), count)}" for n in LINK_NAMES if n in flex)
        own = all(getattr(st.links, n).model == model for n in LINK_NAMES)  # the study's discretisation
        study, home = with_link_model(st, model), None
        for pose, angle in (("home", ref.start), ("target", target_angle(ref))):
            modal = (res if own and angle == ref.start
                     else run_modes(study, pattern, angle, count=None, home=home, compiled=False))
            home = modal.home
            pm = summarise_modes(modal, pose)
            f = ", ".join(f"{x:.1f}" for x in pm.frequencies) + " Hz" if pm.success else f"not computed: {pm.message}"
            click.echo(f"  {model} ({sizes}) at {pose} q = {angle:.4g} rad: {f}")
