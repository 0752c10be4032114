"""`python -m mdecli <command>`: the Python side of `./mde`.

`setup` needs only the standard library; every other command runs inside the workspace
environment that `./mde` prepares.
"""
from __future__ import annotations

import argparse
import os
import sys


def _parser() -> argparse.ArgumentParser:
    """`./mde`'s commands, each one's arguments in `_<command>_arguments`."""
    p = argparse.ArgumentParser(prog='./mde', description='Model-precondition planning stack for a Franka Panda.')
    sub = p.add_subparsers(dest='command', required=True, metavar='command')
    _setup_arguments(sub.add_parser('setup', help='create .venv, install pinned packages, build ros_ws'))
    _test_arguments(sub.add_parser('test', help='run the test suite (extra arguments go to pytest)'))
    _up_arguments(sub.add_parser('up', help='bring the node graph up in the foreground'))
    _demo_arguments(sub.add_parser('demo', help='the main job on the emulated Panda'))
    _plan_arguments(sub.add_parser('plan', help='send a PlanTask goal to a running graph'))
    _collect_arguments(sub.add_parser('collect', help='record executed transitions into a bag'))
    _train_arguments(sub.add_parser('train', help='train the MDEs from bags'))
    _ensemble_arguments(sub.add_parser('ensemble',
                                       help='MDEs of several training seeds as one ensemble, kappa chosen on validation bags'))
    _conformal_arguments(sub.add_parser('conformal', help='preconditions with a stated risk: d_hat thresholds '
                                                         'calibrated so that false holds stay below alpha'))
    _eval_arguments(sub.add_parser('eval', help='the evaluation harness'))
    _calibrate_arguments(sub.add_parser('calibrate',
                                        help="estimate the cameras' calibration and write the calibration file: the "
                                             "emulated cell's, or with --cell a running cell's through its topics"))
    props = sub.add_parser('props', help="a task's props as the lab builds them: sizes, masses and where they stand")
    props.add_argument('--task', default='rod_in_box', help='rod_in_box, rod_in_drawer, or a task file (.yaml)')
    _check_cell_arguments(sub.add_parser('check-cell',
                                         help='bring-up check of a real cell (or the simulated lab) with the hardware stack up'))
    return p


def _setup_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--rebuild', action='store_true', help='rebuild the workspace even if nothing changed')
    p.add_argument('--relock', action='store_true', help='re-resolve requirements.in into requirements.lock')
    p.add_argument('--deps-only', action='store_true',
                   help='only the virtual environment and its packages, not the workspace (Docker dependency layer)')


def _test_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('pytest_args', nargs=argparse.REMAINDER)


def _up_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--config', default='config/stack/emulated.yaml', help='stack file (YAML)')
    p.add_argument('--without', default='', metavar='NODE[,NODE]',
                   help='leave these nodes of the stack out, e.g. --without foxglove,viz')
    p.add_argument('--only', default='', metavar='NODE[,NODE]',
                   help='start only these nodes of the stack, e.g. --only mde (one container per node)')
    p.add_argument('--arms', type=int, default=0,
                   help='start N arms, each under its namespace /arm_K (its bridge, perception and planner; the '
                        'model and MDE services are shared); 0: one arm under the root namespace (default)')
    p.add_argument('--first-arm', type=int, default=0,
                   help='with --arms: the first arm\'s number (another host on the domain: --first-arm 2)')
    p.add_argument('--arms-only', action='store_true',
                   help='with --arms: only the arms, the shared services run on another host of the domain')


def _demo_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--config', default='config/stack/emulated.yaml')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--task', default='rod_in_box', help='rod_in_box, rod_in_drawer or rod_under_bar')
    p.add_argument('--without', default='', metavar='NODE[,NODE]', help='leave these nodes out, e.g. foxglove,viz')
    p.add_argument('--domain', type=int, default=None,
                   help='ROS domain id (default: a free one of its own, so it never drives another graph)')


def _plan_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--task', required=True, help='rod_in_box | rod_in_drawer | rod_under_bar')
    p.add_argument('--method', default='multi_queue', help='multi_queue | one_queue | random | single_model')
    p.add_argument('--models', nargs='*', help="models to use (default: the task's); single_model takes one")
    p.add_argument('--rod', default='', help='target rod (default: chosen by the seed)')
    p.add_argument('--execute', action='store_true', help='execute the plan on the arm')
    p.add_argument('--record', action='store_true', help='publish executed steps on /mde/transitions')
    p.add_argument('--open-loop', action='store_true',
                   help='execute the plan as found and stop at the first failure (default: replan from the perceived state)')
    p.add_argument('--max-replans', type=int, default=0, help='closed loop: at most this many replans (0: 5)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--timeout', type=float, default=0.0, help='planning time limit in s (0: the task default)')
    p.add_argument('--explain', action='store_true', help="summarise the goal's search record")
    p.add_argument('--no-reset', action='store_true', help='plan from the scene as it is (no reset_scene)')
    p.add_argument('--arm', default='', help='the arm to plan for under ./mde up --arms (arm_0, arm_1, ...; default: '
                                              'the root namespace\'s)')


def _collect_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--task', required=True)
    p.add_argument('--episodes', type=int, required=True)
    p.add_argument('--out', required=True)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--direct', action='store_true',
                   help='execute generated skill calls on the emulated arm in process (no planner)')
    p.add_argument('--perceive', action='store_true',
                   help='with --direct: record the states perception makes of the cameras (the world file\'s sensor '
                        'model, the calibrated camera poses) and draw the skill calls from them, as a planner '
                        'collection does; the true states go beside them')
    p.add_argument('--workers', type=int, default=max(1, os.cpu_count() or 1),
                   help='with --direct: worker processes, one emulated arm each (default: one per core); the bag '
                        'is the same whatever the number')
    p.add_argument('--methods', nargs='+', help='random, single_model (each model), single_model:NAME, multi_queue, ...')
    p.add_argument('--allow-evaluation-seeds', action='store_true',
                   help="collect on seeds of ./mde eval's range anyway (config/seeds.yaml: refused by default)")
    p.add_argument('--disturbance', default='none', choices=['none', 'first_drop_slips'],
                   help='with --direct: the emulated world made to differ from any plan (first_drop_slips: each '
                        "episode's first drop loses its rod), for data from the states a closed loop meets")
    p.add_argument('--arms', type=int, default=0,
                   help='through the planner: start N arms (/arm_0 ...) and spread the episodes over them, one bag '
                        'per arm under --out (0: one arm, one bag at --out); with --attach: wait for N arms')
    p.add_argument('--attach', action='store_true',
                   help='through the planner: use the arms already on the domain (./mde up --arms N, this host or '
                        'others) instead of starting a graph; one recorder per arm is started here')
    p.add_argument('--config', default='config/stack/emulated.yaml', help='stack file of the graph to collect with')
    p.add_argument('--timeout', type=float, default=60.0, help='planning time limit per goal (s)')
    p.add_argument('--record-visuals', action='store_true',
                   help='also record camera images, markers and frames (for a replay in Foxglove; large)')
    p.add_argument('--render-during-skills', action='store_true',
                   help="the stack's camera frames (at 2 Hz, while skills run too, after each reset); by default "
                        "a collection's arms render only at each goal's start and after each skill, which costs "
                        "the bridge and perception about half the CPU; on with --record-visuals")


def _train_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--bags', nargs='+', required=True)
    p.add_argument('--out', required=True)
    p.add_argument('--test-bags', nargs='+', help='a separate collection run to report accuracy on')
    p.add_argument('--repair', action='store_true', help='first rewrite bags whose recorder was killed')
    p.add_argument('--seed', type=int, default=0,
                   help='training seed (split, noise copies, initial weights); metadata.json records it')
    p.add_argument('--drop-failed', action='store_true',
                   help='leave out the skills that failed on the arm (the rod lost in transit, a grasp on nothing), as '
                        'artifacts up to 4b559a2e64ae were trained; default: keep them, labelled with what they left')
    p.add_argument('--init', metavar='DIR',
                   help='refine these MDEs (an artifact directory, e.g. the shipped '
                        'src/mde_estimators/mde_estimators/mde_default) with the bags instead of training from scratch')


def _ensemble_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--members', nargs='+', required=True, help='artifact directories of ./mde train --seed 0, 1, 2, ...')
    p.add_argument('--val-bags', nargs='+', required=True, help='bags of validation seeds (config/seeds.yaml)')
    p.add_argument('--test-bags', nargs='+', help='held-out bags for the accuracy table')
    p.add_argument('--out', required=True)


def _conformal_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--artifact', help='the MDE artifact directory to calibrate (default: the shipped mde_default)')
    p.add_argument('--calibration-bags', nargs='+', required=True,
                   help="bags of the calibration seed range (config/seeds.yaml), the calibration's own split")
    p.add_argument('--alpha', type=float, default=0.01,
                   help='the false-hold risk allowed per skill and model: P(d >= d_max and the precondition holds)')
    p.add_argument('--confidence', type=float, default=0.95, help='the confidence the bound holds with')
    p.add_argument('--method', default='risk', choices=('risk', 'quantile', 'none'),
                   help='risk: bound the false holds themselves (default); quantile: split conformal residuals; '
                        'none: keep the thresholds (d_max) and state their risk')
    p.add_argument('--test-bags', nargs='+', help='held-out bags: accuracy.md with the realized false holds beside alpha')
    p.add_argument('--out', required=True, help='where the calibrated artifact goes (the weights are copied unchanged)')


def _eval_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--tasks', nargs='*', help='default: rod_in_box rod_in_drawer, the paper\'s '
                                          '(rod_under_bar: name it; about 30 min for 20 seeds)')
    p.add_argument('--methods', nargs='*', help="multi_queue one_queue random single_model (each model) or "
                                                 "single_model:<model>, executed open loop (the paper's); a "
                                                 "+closed_loop suffix executes closed loop; default: all of them "
                                                 "open loop, then all closed loop")
    p.add_argument('--seeds', type=int, default=10, help='start states per task')
    p.add_argument('--seed-base', type=int, default=10000, help='first seed (training collections use 0 on)')
    p.add_argument('--timeout', type=float, default=60.0, help='planning time limit per run (s)')
    p.add_argument('--no-execute', action='store_true', help='plan only')
    p.add_argument('--disturbance', default='none', choices=['none', 'first_drop_slips'],
                   help="emulation only: make the world differ from the plans (first_drop_slips: each goal's first "
                        'drop loses its rod a quarter of the way), to compare open and closed loop')
    p.add_argument('--attach', action='store_true', help='use the graph already running instead of starting one')
    p.add_argument('--config', default='config/stack/emulated.yaml', help='stack to bring up (without --attach)')
    p.add_argument('--domain', type=int, help='ROS domain for the graph it starts (default: one of its own)')
    p.add_argument('--out', required=True)


def _calibrate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--cell-seed', type=int, default=None, help="which emulated cell (default: the world file's cell_seed)")
    p.add_argument('--poses', type=int, default=12, help='arm poses of the wrist camera over the target')
    p.add_argument('--overhead-frames', type=int, default=8, help='frames of the overhead camera (averaged)')
    p.add_argument('--sensor-model', default='d435', choices=['none', 'd435'],
                   help='the emulated cameras (none: exact images at the design poses)')
    p.add_argument('--nominal', default='config/calibration/nominal.yaml',
                   help='the design calibration, the estimate\'s start')
    p.add_argument('--out', default=None,
                   help='calibration file to write (default: config/calibration/emulated.yaml; with --cell, '
                        'config/calibration/cell.yaml)')
    cell = p.add_argument_group('a cell through its topics (--cell)')
    cell.add_argument('--cell', action='store_true',
                      help='calibrate the running cell (a real one or a simulated lab) through the hardware stack\'s '
                           'topics and the bridge\'s move_tool, from a ChArUco board on the table')
    cell.add_argument('--yes', action='store_true',
                      help='replace the current file even where the new estimate explains the images worse')
    cell.add_argument('--camera-namespace', default='camera', help="the camera drivers' namespace (realsense2_camera's: camera)")
    cell.add_argument('--overhead-camera', default='overhead_camera',
                      help="the overhead camera's name on its driver's topics (/<namespace>/<name>/color/...)")
    cell.add_argument('--hand-camera', default='hand_camera', help="the wrist camera's name on its driver's topics")
    cell.add_argument('--board-at', type=_xy, default=None, metavar='X,Y',
                      help='where the board lies on the table (default: found by the overhead camera)')
    cell.add_argument('--max-rms', type=float, default=1.0, help='the largest reprojection error (rms, px) accepted')
    cell.add_argument('--pose-seed', type=int, default=0, help='which poses of the wrist camera over the board')
    cell.add_argument('--speed', type=float, default=0.0,
                      help="the wrist camera's moves, m/s along each line (0: the bridge's own, 0.1)")
    cell.add_argument('--timeout', type=float, default=30.0, help='seconds to wait for the topics and the bridge')


def _xy(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: expected X,Y in metres (e.g. 0.5,0.05)') from None
    return x, y


def _check_cell_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--task', default='rod_in_box', help='the task whose workspace the arm must reach')
    p.add_argument('--calibration', default='config/calibration/cell.yaml',
                   help="the cell's calibration file (the one calibration_publisher sends on /tf_static)")
    p.add_argument('--listen', type=float, default=5.0, help='seconds to listen to the topics')
    p.add_argument('--min-rate', type=float, default=1.0, help='the slowest camera rate that passes (Hz)')


def _not_yet(what: str) -> int:
    print(f'mde: {what} is not there yet: it arrives with the MDE issue. '
          f'What runs today: ./mde up, ./mde demo, ./mde plan, ./mde eval, ./mde calibrate, ./mde test.', file=sys.stderr)
    return 3


def _user_error(exc: BaseException) -> str | None:
    """The one line to print for a mistake a user can fix (a missing or malformed file, a stack
    file that is wrong), or None for anything else, which keeps its traceback."""
    launcher = sys.modules.get(f'{__package__}.launcher')   # not imported: it raised nothing
    if launcher is not None and isinstance(exc, launcher.LaunchError):
        return str(exc)
    if isinstance(exc, (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)) and exc.filename:
        return f'{exc.strerror}: {exc.filename}'
    return None


def _names_tests(pytest_args: list[str], root) -> bool:
    """Whether `./mde test ARGS` picks its own tests (a path, a node id, -m or -k), so that it is
    one pytest run as given; options alone (-q, -x, --lf) keep the whole suite's two runs."""
    for arg in pytest_args:
        if arg[:2] in ('-m', '-k'):
            return True
        if not arg.startswith('-') and (root / arg.split('::')[0]).exists():
            return True
    return False


def main(argv: list[str] | None = None) -> int:
    """Every subcommand reports a user's small mistake the same way: one line, exit code 2."""
    argv = sys.argv[1:] if argv is None else argv
    try:
        return _main(argv)
    except Exception as exc:
        line = _user_error(exc)
        if line is None:
            raise
        print(f'mde {argv[0]}: {line}' if argv else f'mde: {line}', file=sys.stderr)
        return 2


def _main(argv: list[str]) -> int:
    if argv[:1] == ['test']:
        # everything after `test` belongs to pytest, options included
        import subprocess

        from .setup_env import ROOT
        pytest = [sys.executable, '-m', 'pytest']
        extra = argv[1:]
        if _names_tests(extra, ROOT):
            return subprocess.call([*pytest, *extra], cwd=str(ROOT))
        # the whole suite (options such as -q or -x apply to both runs): two workers, then the
        # modules marked `alone` (graphs heavy enough to starve a module beside them on two
        # cores, e.g. two arms) with nothing beside them
        first = subprocess.call([*pytest, *extra, '-m', 'not alone'], cwd=str(ROOT))
        second = subprocess.call([*pytest, *extra, '-m', 'alone', '-n', '0'], cwd=str(ROOT))
        return first or (0 if second == 5 else second)    # 5: nothing marked alone
    args = _parser().parse_args(argv)
    if args.command == 'setup':
        from . import setup_env
        try:
            if args.relock:
                setup_env.relock()
            setup_env.setup(force_build=args.rebuild, deps_only=args.deps_only)
        except setup_env.SetupError as exc:
            print(f'mde setup: {exc}', file=sys.stderr)
            return 1
        return 0
    if args.command == 'up':
        from .launcher import LaunchError, run_stack
        try:
            return run_stack(args.config, without=[n.strip() for n in args.without.split(',') if n.strip()],
                             only=[n.strip() for n in args.only.split(',') if n.strip()], arms=args.arms,
                             first_arm=args.first_arm, arms_only=args.arms_only)
        except LaunchError as exc:
            print(f'mde up: {exc}', file=sys.stderr)
            return 2
    if args.command == 'plan':
        from .plan import run_plan
        return run_plan(args)
    if args.command == 'eval':
        from .eval import run_eval
        return run_eval(args)
    if args.command == 'demo':
        from .demo import run_demo
        from .domains import use_demo_domain
        from .launcher import LaunchError
        use_demo_domain(args.domain)
        try:
            return run_demo(args.config, seed=args.seed, without=[n.strip() for n in args.without.split(',') if n.strip()],
                            task_name=args.task)
        except LaunchError as exc:
            print(f'mde demo: {exc}', file=sys.stderr)
            return 2
    if args.command == 'train':
        from .train import main as train_main
        return train_main(args)
    if args.command == 'ensemble':
        from .ensemble import main as ensemble_main
        return ensemble_main(args)
    if args.command == 'conformal':
        from .conformal import main as conformal_main
        return conformal_main(args)
    if args.command == 'collect':
        from .collect import main as collect_main
        return collect_main(args)
    if args.command == 'props':
        from .props import main as props_main
        return props_main(args)
    if args.command == 'check-cell':
        from .check_cell import main as check_main
        return check_main(args)
    if args.command == 'calibrate':
        from .calibrate import main as calibrate_main
        return calibrate_main(args)
    return _not_yet(f'./mde {args.command}')


def _stop_on_sigterm() -> None:
    """SIGTERM (a `kill`, a CI timeout, a session's end) unwinds like Ctrl-C: every command that
    brought nodes up (eval, collect, demo, ...) stops them in its `finally` on the way out. The
    nodes run in sessions of their own, so without this they would outlive it."""
    import signal

    def interrupt(signum: int, _frame: object) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)
    signal.signal(signal.SIGTERM, interrupt)


if __name__ == '__main__':
    _stop_on_sigterm()
    sys.exit(main())
