"""The LAMMPS input deck of one DEM repeat, written from the case (appendix C, section 6).

The deck is plain LAMMPS input that runs with any LAMMPS built with the GRANULAR package:
``mpiexec -n K lmp -in in.deck`` runs all its stages from scratch, and
``... -in in.deck -var start steady`` (or ``transient``) resumes from the restart file the
previous stage wrote. Every stage after the first begins with ``clear`` + ``read_restart``,
so a resumed run does exactly what an uninterrupted one does.

Model (app. C): units lj with d = rho_* = V0 = 1, ``dimension 2``, ``atom_style sphere`` with
disk masses pi r^2 rho_* (``set density/disc``) and disk inertia m r^2/2 (``fix nve/sphere
disc``); ``pair_style granular`` with ``hooke kn eta_n ... damping velocity`` (linear spring,
dashpot force per velocity: e = 0.90 for two d = 1 disks) and ``tangential linear_history
kt x_gamma_t mu_p`` (tangential spring with history, Coulomb truncation, tangential
dashpot eta_t = x_gamma_t eta_n, 0 by default).

Stages:

1. ``prepare``: random placement (with overlaps) in the L x H box, frictionless elastic
   contacts, displacement per step capped (``fix nve/limit``) and the kinetic energy held at
   ``dem.prepare_temperature`` by rescaling (``fix temp/rescale``) for 60 % of
   ``dem.prepare_time``, then cooled 1000-fold with free ``nve/sphere`` motion; velocities
   are zeroed and ``prepare.restart`` is written.
2. ``steady``: frictional contacts, u = z/H, w = 0 imposed (``velocity ramp``, (3.10)),
   Lees–Edwards shear for ``dem.steady_time``; ``steady.dump`` frames every
   ``dem.steady_dump_interval`` in the last ``dem.steady_window``; ``steady.restart``.
3. ``transient``: velocities replaced by the ``[initial]`` field (``dem/velocity_field.py``),
   run to ``continuum.t_end``; ``transient.dump`` frames at ``case.output_times`` measured
   from the replacement (t = 0 is the first frame), and every ``dem.transient_dump_interval``
   when that is > 0; ``transient.restart``.

With ``forcing.amplitude`` F > 0 both shearing stages add the body force of the Kolmogorov
cell, f_x = m F sin(2 pi n y/H) less its instantaneous mean (``fix addforce`` with an
atom-style variable, :func:`_forcing`); with F = 0 (the default) the deck is unchanged.

Each shearing stage writes ``series_<stage>.dat`` (``fix ave/time`` averages over
``dem.series_interval`` of samples every SERIES_NEVERY steps): pressure (Pxx + Pyy)/2, Pxy,
Pxx and Pyy of ``compute pressure`` with the ``temp/deform`` bias (kinetic part about
u = V0 y/H), the granular temperature, and the total translational and rotational kinetic
energies; and ``slabs_<stage>.dat`` (``fix ave/chunk`` over ``dem.slab_interval`` in slabs
of about ``dem.slab_height``): centre-counted density, mean velocity and stress per slab.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from icidr.case import CaseError
from icidr.provenance import versions
from dem.lees_edwards import V0, cell_length, shear_rate
from dem.velocity_field import replacement_commands

STAGES = ("prepare", "steady", "transient")
DUMP_COLUMNS = ("id type radius mass x y vx vy omegaz "
                "c_stress[1] c_stress[2] c_stress[4]")
SKIN = 0.2  # neighbour skin (in d): larger than any displacement between list checks
PREPARE_MAX_STEP = 0.01  # largest displacement per step (in d) while overlaps are large
PREPARE_HOT_FRACTION = 0.6
PREPARE_COOLING = 1e-3
THERMO_EVERY = 0.5  # time between thermo (progress) lines
SERIES_NEVERY = 10  # sampling stride (steps) of the series averages


def _steps(t: float, dt: float) -> int:
    return int(round(t / dt))


@dataclass(frozen=True)
class Schedule:
    """Absolute LAMMPS timesteps of every stage boundary and every dump frame."""

    dt: float
    prepare_hot: int
    prepare_end: int
    window_start: int
    steady_end: int
    transient_end: int
    steady_frames: tuple[int, ...]
    transient_frames: tuple[int, ...]
    series_every: int
    slab_every: int
    stage_end: dict = field(default_factory=dict)

    @property
    def transient_t0(self) -> int:
        """Timestep of the velocity replacement: transient t = 0 (first transient frame)."""
        return self.steady_end

    def stage_start(self, stage: str) -> int:
        return {"prepare": 0, "steady": self.prepare_end,
                "transient": self.steady_end}[stage]


def _every(interval: float, dt: float) -> int:
    """Steps of an averaging interval: a multiple of the sampling stride SERIES_NEVERY."""
    return max(SERIES_NEVERY, SERIES_NEVERY * round(interval / dt / SERIES_NEVERY))


def schedule(case) -> Schedule:
    d = case.dem
    dt = d.dt
    if d.steady_window > d.steady_time:
        raise CaseError(f"dem.steady_window = {d.steady_window!r}: allowed is <= "
                        f"dem.steady_time = {d.steady_time!r}")
    hot = _steps(PREPARE_HOT_FRACTION * d.prepare_time, dt)
    prep_end = hot + max(1, _steps((1 - PREPARE_HOT_FRACTION) * d.prepare_time, dt))
    steady_end = prep_end + max(1, _steps(d.steady_time, dt))
    window_start = steady_end - _steps(d.steady_window, dt)
    k = max(1, _steps(d.steady_dump_interval, dt))
    steady_frames = tuple(range(window_start, steady_end + 1, k))
    t_end = case.continuum.t_end
    transient_end = steady_end + max(1, _steps(t_end, dt))
    tr = {steady_end + _steps(t, dt) for t in case.output_times}
    if d.transient_dump_interval > 0:  # extra frames (figures, fluctuations), same clock
        n_extra = int(np.floor(t_end / d.transient_dump_interval + 1e-9))
        tr |= {steady_end + _steps(i * d.transient_dump_interval, dt)
               for i in range(n_extra + 1)}  # i*interval: the output times' own steps
    tr = sorted(tr)
    n_int = _every(d.series_interval, dt)
    return Schedule(dt, hot, prep_end, window_start, steady_end, transient_end,
                    steady_frames, tuple(tr), n_int,
                    n_int * max(1, round(d.slab_interval / (n_int * dt))),
                    {"prepare": prep_end, "steady": steady_end, "transient": transient_end})


def pair_coeff(case, *, friction: bool = True, damping: bool = True) -> str:
    """The ``pair_coeff`` line of appendix C (frictionless/elastic variants for preparation)."""
    d = case.dem
    eta_n = d.eta_n if damping else 0.0
    if friction:
        if d.eta_t > 0 and d.eta_n == 0:
            raise CaseError(f"dem.eta_t = {d.eta_t!r} needs dem.eta_n > 0 (LAMMPS sets the "
                            "tangential dashpot as a multiple of the normal one)")
        xgt = d.eta_t / d.eta_n if d.eta_n > 0 else 0.0
        tang = f"tangential linear_history {d.kn * d.kt_over_kn!r} {xgt!r} {d.mu_p!r}"
    else:
        tang = "tangential linear_nohistory 0.0 0.0"
    return f"pair_coeff * * hooke {d.kn!r} {eta_n!r} {tang} damping velocity"


def _common(case, sch: Schedule) -> list[str]:
    return [
        "comm_modify vel yes  # ghosts carry velocities (dashpot, friction, Lees-Edwards shift)",
        f"neighbor {SKIN} bin",
        "neigh_modify delay 0 every 1 check yes",
        f"timestep {sch.dt!r}",
        "pair_style granular",
        "fix twod all enforce2d",
    ]


def _thermo(sch: Schedule, columns: str) -> list[str]:
    return [f"thermo_style custom step time atoms {columns}",
            "thermo_modify lost error norm no flush yes",
            f"thermo {max(1, _steps(THERMO_EVERY, sch.dt))}"]


def _shear_block(case, sch: Schedule, stage: str) -> list[str]:
    """Lees–Edwards deformation, the biased computes and the series of this stage."""
    rate = shear_rate(case)
    n = sch.series_every
    return [
        f"fix shear all deform 1 xy erate {rate!r} remap v  # Lees-Edwards: top at +V0",
        "compute temp_deform all temp/deform  # about the streaming profile u = V0 y/H",
        "compute stress all stress/atom temp_deform  # per-atom stress x area (-virial)",
        "compute press all pressure temp_deform",
        "compute omega all property/atom omegaz",
        "variable erot_disk atom 0.25*mass*radius*radius*c_omega*c_omega  # I = m r^2/2",
        "compute ke_rot all reduce sum v_erot_disk",
        "compute ke_tot all ke",
        f"fix series all ave/time {SERIES_NEVERY} {n // SERIES_NEVERY} {n} c_press "
        f"c_press[4] c_temp_deform c_ke_tot c_ke_rot c_press[1] c_press[2] "
        f"file series_{stage}.dat",
        *_slabs(case, sch, stage),
        *_forcing(case),
        *_thermo(sch, "c_temp_deform c_press c_press[4]"),
    ]


def _forcing(case) -> list[str]:
    """Kolmogorov forcing (``[forcing]``): f_x = m F sin(2 pi n y/H) on each disk minus m
    times the instantaneous mean acceleration sum_j m_j F sin(2 pi n y_j/H)/sum_j m_j, so the
    total force is zero every step (no drift of the centre of mass); none when F = 0."""
    F, n = case.forcing.amplitude, case.forcing.mode
    if F == 0:
        return []
    return [
        f"variable kolmo_f atom mass*{F!r}*sin(2.0*PI*{n}*y/ly)  # forcing.amplitude, mode",
        "compute kolmo_sum all reduce sum v_kolmo_f",
        "variable kolmo_acc equal c_kolmo_sum/mass(all)  # the mean acceleration",
        "variable kolmo_fx atom v_kolmo_f-mass*v_kolmo_acc  # mean force removed",
        "fix kolmo all addforce v_kolmo_fx 0.0 0.0",
    ]


def _slabs(case, sch: Schedule, stage: str) -> list[str]:
    """Per-slab time averages (``fix ave/chunk``) over ``dem.slab_interval``: centre-counted
    mass density, mean velocity and summed per-atom stress x area (norm all: per-atom means;
    dem.outputs.read_slabs turns them into slab stresses)."""
    n_slabs = max(1, round(case.cell.H / case.dem.slab_height))
    n = sch.slab_every
    return [
        f"compute slab all chunk/atom bin/1d y 0.0 {1.0 / n_slabs!r} units reduced",
        f"fix slabs all ave/chunk {SERIES_NEVERY} {n // SERIES_NEVERY} {n} slab "
        f"density/mass vx vy c_stress[1] c_stress[2] c_stress[4] norm all "
        f"file slabs_{stage}.dat format \" %.12g\"",
    ]


def _dump(name: str, every_var: str) -> list[str]:
    return [f"dump {name} all custom 1 {name}.dump {DUMP_COLUMNS}",
            f"dump_modify {name} every v_{every_var} first yes sort id format float %.10g"]


def _next_step_variable(name: str, steps) -> list[str]:
    """Equal-style variable giving the next dump step after ``step`` from a list of steps."""
    steps = list(steps)
    big = steps[-1] + 10 ** 9
    terms = [str(steps[1] if len(steps) > 1 else big)]
    for a, b in zip(steps[1:], steps[2:] + [big]):
        terms.append(f"{b - a}*(step>={a})")
    lines, chunk = [], 50
    parts = [terms[i:i + chunk] for i in range(0, len(terms), chunk)]
    for i, p in enumerate(parts):
        lines.append(f"variable {name}_{i} equal \"{'+'.join(p)}\"")
    lines.append(f"variable {name} equal \"{'+'.join(f'v_{name}_{i}' for i in range(len(parts)))}\"")
    return lines


def _restart(stage: str) -> list[str]:
    return [f"write_restart {stage}.restart.part",
            f"shell mv {stage}.restart.part {stage}.restart  # the stage is complete"]


def _prepare(case, sch: Schedule, seed: int) -> list[str]:
    d = case.dem
    L, H = cell_length(case), case.cell.H
    n_each = d.n_particles // len(d.diameters)
    T = d.prepare_temperature
    lines = [
        "# ---------------------------------------------------------------- stage prepare",
        "units lj",
        "dimension 2",
        "atom_style sphere",
        "boundary p p p",
        f"region cell prism 0.0 {L!r} 0.0 {float(H)!r} -0.5 0.5 0.0 0.0 0.0 units box",
        f"create_box {len(d.diameters)} cell",
    ]
    for k, diam in enumerate(d.diameters, start=1):
        lines.append(f"create_atoms {k} random {n_each} {seed * 10 + k} NULL  # d = {diam}")
    for k, diam in enumerate(d.diameters, start=1):
        lines.append(f"set type {k} diameter {float(diam)!r}")
    lines += [
        f"set group all density/disc {d.density!r}  # disk masses pi r^2 rho_* (after diameter)",
        *_common(case, sch),
        pair_coeff(case, friction=False, damping=False) + "  # elastic, frictionless",
        f"velocity all create {T!r} {seed} dist gaussian",
        f"fix integ all nve/limit {PREPARE_MAX_STEP}",
        f"fix hold_ke all temp/rescale 10 {T!r} {T!r} 0.0 1.0  # kinetic energy held small",
        *_thermo(sch, "temp press pxy"),  # 6 columns like the shearing stages (progress)
        f"run {sch.prepare_hot}",
        "unfix integ",
        "unfix hold_ke",
        "fix integ all nve/sphere disc",
        f"fix hold_ke all temp/rescale 10 {T!r} {T * PREPARE_COOLING!r} 0.0 1.0  # cool down",
        f"run {sch.prepare_end - sch.prepare_hot}",
        "unfix hold_ke",
        "velocity all set 0.0 0.0 0.0 units box",
        "set group all omega 0.0 0.0 0.0",
        *_restart("prepare"),
    ]
    return lines


def _resume(stage: str, previous: str, case, sch: Schedule) -> list[str]:
    return [
        f"# ---------------------------------------------------------------- stage {stage}",
        "clear",
        f"label stage_{stage}",
        f"read_restart {previous}.restart",
        *_common(case, sch),
        pair_coeff(case) + "  # app. C: Hookean with history, Coulomb mu_p",
        "fix integ all nve/sphere disc  # disk moment of inertia m r^2/2",
    ]


def _steady(case, sch: Schedule) -> list[str]:
    H = float(case.cell.H)
    f = sch.steady_frames
    k = f[1] - f[0] if len(f) > 1 else 10 ** 9
    return [
        *_resume("steady", "prepare", case, sch),
        f"velocity all ramp vx 0.0 {V0!r} y 0.0 {H!r} sum no units box  # u = z/H (3.10)",
        "velocity all set NULL 0.0 NULL units box  # w = 0",
        *_shear_block(case, sch, "steady"),
        f"run {sch.window_start - sch.prepare_end}",
        f"variable steady_next equal \"{f[0]} + {k}*(floor((step-{f[0]})/{k})+1)\"",
        *_dump("steady", "steady_next"),
        f"run {sch.steady_end - sch.window_start}",
        "undump steady",
        *_restart("steady"),
    ]


def _transient(case, sch: Schedule) -> list[str]:
    before, after = replacement_commands(case)
    return [
        *_resume("transient", "steady", case, sch),
        *_shear_block(case, sch, "transient"),
        *before,
        "run 0 post no  # makes the computes current",
        *after,
        *_next_step_variable("transient_next", sch.transient_frames),
        *_dump("transient", "transient_next"),
        f"run {sch.transient_end - sch.steady_end}",
        "undump transient",
        *_restart("transient"),
    ]


def header(case, *, repeat: int, seed: int, ranks: int) -> str:
    """Provenance comment block: what made the deck, with which case, seed, ranks, versions."""
    v = ", ".join(f"{k} {x}" for k, x in versions().items())
    return "\n".join([
        "icidr DEM deck: 2-D polydisperse disks, Lees-Edwards shear cell",
        "(Schaeffer et al., J. Fluid Mech. 2019, appendix C and section 6)",
        f"repeat {repeat}, seed {seed}, MPI ranks {ranks}",
        f"versions: {v}",
        f"run: mpiexec -n {ranks} lmp -in in.deck   (any LAMMPS with the GRANULAR package)",
        "case:", *("  " + line for line in case.to_toml().splitlines()), ""])


def deck_text(case, *, seed: int, ranks: int, stages=STAGES, repeat: int = 0) -> str:
    """The whole deck for ``stages`` (a contiguous part of prepare, steady, transient)."""
    stages = tuple(stages)
    bad = [s for s in stages if s not in STAGES]
    if bad or not stages:
        raise CaseError(f"stages {stages!r}: allowed are {', '.join(STAGES)}")
    idx = sorted(STAGES.index(s) for s in stages)
    if idx != list(range(idx[0], idx[-1] + 1)):
        raise CaseError(f"stages {stages!r}: must be consecutive, e.g. prepare,steady")
    stages = tuple(STAGES[i] for i in idx)
    sch = schedule(case)
    first = stages[0]
    head = header(case, repeat=repeat, seed=seed, ranks=ranks)
    lines = [*(f"# {h}" if h else "#" for h in head.splitlines()),
             f"variable start index {first}  # resume: lmp -in in.deck -var start STAGE",
             f"if \"${{start}} == {first}\" then \"log log.lammps\" "
             "else \"log log.lammps append\"",
             f"if \"${{start}} != {first}\" then \"jump SELF stage_${{start}}\""]
    blocks = {"prepare": lambda: _prepare(case, sch, seed),
              "steady": lambda: _steady(case, sch),
              "transient": lambda: _transient(case, sch)}
    for s in stages:
        block = blocks[s]()
        if s == first and s != "prepare":
            # the deck starts from the restart of the previous stage: no 'clear' needed
            block = [line for line in block if line != "clear"]
        lines += block
    lines.append("print \"icidr: all stages finished\"")
    return "\n".join(lines) + "\n"

