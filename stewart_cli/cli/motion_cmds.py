"""`stewart move`, `home`, `status`, `estop`: commands that talk to the backend."""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING, Annotated, Any

import typer

from stewart_cli.cli.closed_loop_options import (
    ITERATIONS,
    SETTLE,
    TOLERANCE_DEG,
    TOLERANCE_MM,
    refuse_without_closed_loop,
)
from stewart_cli.cli.context import (
    INVOCATION,
    CliState,
    Invocation,
    JsonFlag,
    emit,
    run_recorders,
    state,
    table,
)
from stewart_cli.cli.pose_options import PITCH, ROLL, YAW, X, Y, Z, pose_from_flags
from stewart_cli.wording import plural

if TYPE_CHECKING:
    from stewart_cli.experiments.move import MoveResult
    from stewart_cli.geometry import Pose
    from stewart_cli.recording import Recorder
    from stewart_cli.session import Session

TORQUE_REENABLED = "torque was off: re-enabled"
NOT_MEASURED = "not measured"


def register(app: typer.Typer) -> None:
    app.command("move")(move)
    app.command("home")(home)
    app.command("status")(status)
    app.command("estop")(estop)
    app.command("demo")(demo)


def recorder_for(cli: CliState, kind: str, session: Session | None = None,
                 **meta: Any) -> contextlib.AbstractContextManager:
    """A Recorder for a run that moves the platform (or a null context with --no-record).

    Checks ``--runs`` now, before anything moves; the file itself is created by the runner
    once the run has passed its checks, so a refused command leaves no recording. ``session``
    is the one the run drives, when it is not the command line's (a replay on the twin)."""
    if not cli.record:
        return contextlib.nullcontext(None)
    from stewart_cli.recording import Recorder, new_run_path
    from stewart_cli.recording.metadata import command_line, session_metadata

    path = new_run_path(kind, cli.runs_dir)
    invocation = INVOCATION.get(Invocation())
    recorder = Recorder(path, kind, {**command_line(invocation.argv, invocation.in_shell),
                                     **session_metadata(session or cli.session), **meta})
    if (opened := run_recorders.get()) is not None:
        opened.append(recorder)
    return recorder


def _run_move(ctx: typer.Context, kind: str, pose_target, as_json: bool) -> None:  # noqa: ANN001
    from stewart_cli.experiments.move import move_to_pose, reachable_joints

    cli = state(ctx)
    session = cli.session
    reachable_joints(session.kinematics, pose_target)  # refuse before the backend is opened
    with recorder_for(cli, kind, target=pose_target.to_mm_deg()) as recorder:
        result = move_to_pose(session.platform, session.kinematics, pose_target, recorder)
    _print_move(result, recorder, as_json, unseen_why(session), kind)


def pose_table(title: str, target: Pose | None, reached: Pose | None,
               error: dict[str, float] | None) -> Any:
    """Commanded, reached and error per axis (mm or deg, as the axis's name says): the one
    table a move and a closed-loop move end with, so both read the same. ``reached`` None: the
    camera did not see the plate, said in its cells."""
    commanded = target.to_mm_deg() if target else {}
    seen = reached.to_mm_deg() if reached else {}
    rows = [[k, v, seen.get(k, NOT_MEASURED), (error or {}).get(k, NOT_MEASURED)]
            for k, v in commanded.items()]
    return table(title, ["axis", "commanded (mm|deg)", "reached (mm|deg)", "error (mm|deg)"],
                 rows)


def unseen_why(session: Session) -> str:
    """Why a run's reached pose is unknown: a hardware session without ``--camera`` has
    nothing to measure with, and "the camera did not see the plate" sent the operator to look
    at a camera there is none of."""
    return ("the camera did not see the plate" if session.has_camera
            else "no camera (--camera SOURCE)")


def _print_move(result: MoveResult, recorder: Recorder | None, as_json: bool, unseen: str,
                kind: str = "move") -> None:
    """A move's (or `home`'s, titled as such: its target is the home pose) result."""
    data = {"status": "ok", **result.summary(),
            "recording": str(recorder.path) if recorder else None}

    def render(out) -> None:  # noqa: ANN001
        title = "home" if kind == "home" else f"move ({result.move.duration_s:.2f} s)"
        out.print(pose_table(title, result.target, result.reached, result.error))
        reached_joints = data["joints_reached_deg"]
        worst = max(abs(a - b) for a, b in zip(reached_joints, data["joints_deg"], strict=True))
        out.print(f"joints reached within {worst:.2f} deg of their goals")
        if result.turned_torque_on:
            out.print(TORQUE_REENABLED, style="yellow")
        if result.reached is None:
            out.print(f"{unseen}: reached pose unknown", style="yellow")
        if recorder:
            out.print(f"recording: {recorder.path}")

    emit(as_json, data, render)


def move(ctx: typer.Context, x: X = 0.0, y: Y = 0.0, z: Z = None, roll: ROLL = 0.0,
         pitch: PITCH = 0.0, yaw: YAW = 0.0,
         closed_loop: Annotated[bool, typer.Option(
             "--closed-loop", help="Measure the reached pose with the camera and correct the "
             "joints until it is within the tolerance (or --iterations corrections), steering "
             "with the learned model's forward network; reports every iteration.")] = False,
         tolerance_mm: TOLERANCE_MM = 0.5, tolerance_deg: TOLERANCE_DEG = 0.1,
         iterations: ITERATIONS = 8, settle: SETTLE = 1.0, json: JsonFlag = False) -> None:
    """Move the plate to a pose through the IK model (--ik); report commanded, reached and
    error."""
    refuse_without_closed_loop(ctx, closed_loop)
    target = pose_from_flags(state(ctx).session.config.home.z_mm, x, y, z, roll, pitch, yaw)
    if closed_loop:
        _run_closed_loop(ctx, target, tolerance_mm, tolerance_deg, iterations, settle, json)
    else:
        _run_move(ctx, "move", target, json)


def _run_closed_loop(ctx: typer.Context, target, tolerance_mm: float,  # noqa: ANN001
                     tolerance_deg: float, iterations: int, settle: float,
                     as_json: bool) -> None:
    import math

    from stewart_cli.experiments.learned_ik import closed_loop_move, forward_network
    from stewart_cli.experiments.move import reachable_joints
    from stewart_cli.experiments.visits import VisitTiming
    from stewart_cli.identity import calibration_hash

    cli = state(ctx)
    cli.require_camera("move --closed-loop")
    session = cli.session
    reachable_joints(session.kinematics, target)  # refuse before the backend is opened
    folder = cli.options.calibration_dir
    forward = forward_network(session.kinematics, folder, session.config,
                              calibration_hash(folder, session.config))
    with recorder_for(cli, "move", target=target.to_mm_deg(), closed_loop=True) as recorder:
        result = closed_loop_move(session.platform, session.kinematics, forward, target,
                                  tolerance_mm, tolerance_deg, iterations,
                                  VisitTiming(hold_s=settle), recorder)
    # not within the tolerance is an outcome, not a failure (the plate is where the last
    # correction left it): exit 0, but a script reading the status is not told "ok"
    data = {"status": "ok" if result.converged else "did_not_converge", **result.summary(),
            "joints_deg": [math.degrees(q) for q in result.joints],
            "recording": str(recorder.path) if recorder else None}

    def render(out) -> None:  # noqa: ANN001
        keys = list(target.to_mm_deg())
        rows = [[number, *(NOT_MEASURED if i.error is None else i.error[k] for k in keys)]
                for number, i in enumerate(result.iterations)]
        out.print(table(f"closed-loop move ({session.kinematics.name} IK): error per iteration",
                        ["iteration", *(f"{k.rsplit('_', 1)[0]} ({k.rsplit('_', 1)[1]})"
                                        for k in keys)], rows))
        index = result.final_index
        final = None if index is None else result.iterations[index]
        out.print(pose_table(f"closed-loop move: after {plural(index, 'correction')}"
                             if final else "closed-loop move: the plate was never seen",
                             target, final.reached if final else None,
                             final.error if final else None))
        verdict = ("within" if result.converged else "not within")
        out.print(f"{verdict} {tolerance_mm:g} mm / {tolerance_deg:g} deg after "
                  f"{plural(len(result.iterations) - 1, 'correction')} ({result.stopped})")
        if result.at_limits:
            config = session.config
            joints = ", ".join(map(str, result.at_limits))
            out.print(f"joint{'s' if len(result.at_limits) > 1 else ''} {joints} "
                      "held at the calibrated limits "
                      f"({math.degrees(config.joint_min):g}..{math.degrees(config.joint_max):g}"
                      " deg): the target is at or past the edge of the workspace", style="yellow")
        if recorder:
            out.print(f"recording: {recorder.path}")

    emit(as_json, data, render)


def home(ctx: typer.Context, json: JsonFlag = False) -> None:
    """Move to the calibrated home (neutral) pose."""
    _run_move(ctx, "home", state(ctx).session.kinematics.home, json)


def status(ctx: typer.Context, json: JsonFlag = False) -> None:
    """Backend, e-stop, present joint state and the observed plate pose."""
    import math

    session = state(ctx).session
    platform = session.platform
    joints = platform.read_joints()
    observation = platform.observe()
    data = {
        "backend": session.backend_name,
        "estop": platform.estop_reason,
        "time_s": joints.stamp,
        "joints_deg": [math.degrees(q) for q in joints.angles],
        "velocities_deg_s": [math.degrees(v) for v in joints.velocities],
        "currents_a": joints.currents,
        "temperatures_c": joints.temperatures,
        "hardware_errors": list(joints.hardware_errors),
        "plate_pose": observation.plate_pose.to_mm_deg() if observation.plate_pose else None,
    }

    def render(out) -> None:  # noqa: ANN001
        out.print(f"backend {session.backend_name}; e-stop "
                  f"{platform.estop_reason or 'clear'}; platform clock {joints.stamp:.3f} s "
                  "(since this session opened it)")
        rows = [[i + 1, data["joints_deg"][i], data["velocities_deg_s"][i],
                 data["currents_a"][i], data["temperatures_c"][i], data["hardware_errors"][i]]
                for i in range(6)]
        out.print(table("joints", ["joint", "angle (deg)", "velocity (deg/s)", "current (A)",
                                   "temperature (C)", "error bits"], rows))
        pose = data["plate_pose"]
        out.print("plate: " + (", ".join(f"{k} {v:.2f}" for k, v in pose.items()) if pose
                               else "not seen"))

    emit(json, data, render)


def estop(
    ctx: typer.Context,
    reset: Annotated[bool, typer.Option("--reset", help="Clear a latched stop.")] = False,
    json: JsonFlag = False,
) -> None:
    """Emergency stop: latch for every process, halt and drop torque on every servo; all
    motion is refused, in every terminal, until `estop --reset`. It latches both platforms the
    calibration knows, the twin and the servo bus on the port (`--port`, else the
    calibration's), whichever `--backend` says, and sends the bus a torque-off broadcast.
    Works while another process (another terminal's `stewart move`) is driving the platform:
    that run stops within one control period with exit 4, and the servos lose torque at once
    (goals cannot move a servo without torque; the plate settles onto its struts). The next
    move after a reset turns torque back on and says so."""
    session = state(ctx).session
    platforms = list(session.latches)
    if reset:
        session.reset_emergency_stop()
        reason, torque = None, "unchanged"
    else:
        stopped = session.emergency_stop()
        reason, torque = stopped.reason, "off" if stopped.torque_off else "not sent"
    data = {"estop": reason, "torque": torque, "platforms": platforms}
    emit(json, data, lambda out: out.print(
        f"e-stop: {reason or 'clear'}; " + ("cleared for " if reset else "latched for ")
        + " and ".join(platforms) + {
            "unchanged": "", "off": "; torque off",
            "not sent": f"; no servo bus on {session.port} to send torque off to (the twin's "
                        "processes stop at the latch)"}[torque]))


def demo(ctx: typer.Context, json: JsonFlag = False) -> None:
    """Tour the six axes and return home (the first thing to run on a new setup)."""
    from stewart_cli.experiments.demo import demo_controller, run_demo

    cli = state(ctx)
    session = cli.session
    demo_controller(session.kinematics)  # refuse an unreachable tour before the backend opens
    with recorder_for(cli, "demo") as recorder:
        results = run_demo(session.platform, session.kinematics, recorder)
    measured = [r.error for r in results if r.error]
    worst = ({key: max(abs(e[key]) for e in measured) for key in measured[0]} if measured
             else None)
    turned_torque_on = any(r.turned_torque_on for r in results)
    data = {"status": "ok", "moves": [r.summary() for r in results], "worst_error": worst,
            "turned_torque_on": turned_torque_on,
            "recording": str(recorder.path) if recorder else None}

    def worst_of(error: dict[str, float], keys: list[str]) -> float | str:
        return max(abs(error[k]) for k in keys) if error else NOT_MEASURED

    def render(out) -> None:  # noqa: ANN001
        rows = []
        for number, r in enumerate(results, start=1):
            target = list(r.target.to_mm_deg().values()) if r.target else []
            keys = list(r.error)
            rows.append([number, ", ".join(f"{v:.1f}" for v in target[:3]),
                         ", ".join(f"{v:.1f}" for v in target[3:]),
                         worst_of(r.error, keys[:3]), worst_of(r.error, keys[3:])])
        out.print(table(f"demo on the {session.backend_name} backend",
                        ["move", "x, y, z (mm)", "roll, pitch, yaw (deg)", "max pos err (mm)",
                         "max rot err (deg)"], rows))
        if turned_torque_on:
            out.print(TORQUE_REENABLED, style="yellow")
        if worst is None:
            out.print(f"{unseen_why(session)}: errors not measured", style="yellow")
        if recorder:
            out.print(f"recording: {recorder.path}")

    emit(json, data, render)
