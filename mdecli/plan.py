"""`./mde plan`: a PlanTask goal against a running graph, with live feedback.

In emulation the scene is first reset to the task with the goal's seed (`--no-reset` plans from
the scene as it is; on real hardware there is no reset). Prints the plan, the model per step and
the figures; `--explain` summarises the goal's search record.
"""
from __future__ import annotations

import re
import sys
from typing import Any


def _feedback_printer(out: Any) -> Any:
    last = {'phase': None}

    def on_feedback(fb: Any) -> None:
        if fb.phase == 'planning':
            evals = ', '.join(str(v) for v in fb.model_evaluations)
            out.write(f'\r[plan] planning {fb.elapsed_s:6.2f} s, {fb.expansions} expansions, evaluations [{evals}]   ')
        else:
            if last['phase'] == 'planning':
                out.write('\n')
            out.write(f'[plan] executing {fb.status}\n')
        out.flush()
        last['phase'] = fb.phase
    return on_feedback


def _search_picture(record: str, doc: Any) -> str:
    """The PNG of the search beside its record: the viz node writes it after each goal; drawn here
    when it is not there (a graph without viz, or not yet)."""
    from mde_planner.record import RecordError
    from mde_viz.search_png import draw_search, picture_path
    png = picture_path(record)
    if not png.is_file():
        try:
            draw_search(doc, png)
        except (OSError, RecordError) as exc:
            return f'none ({exc})'
    return str(png)


def arm_namespace(arm: str) -> str | None:
    """'' for the root namespace's arm, '/arm_K' for an arm of ./mde up --arms; None: not an arm's name."""
    arm = arm.strip().strip('/')
    if not arm:
        return ''
    if re.fullmatch(r'arm_[0-9]+', arm) is None:
        return None
    return '/' + arm


def run_plan(args: Any) -> int:
    from mde_planner.client import PlannerClient, PlannerUnavailable
    from mde_planner.record import load, summarize
    out = sys.stdout
    arm_ns = arm_namespace(getattr(args, 'arm', ''))
    if arm_ns is None:
        print(f'[plan] --arm {args.arm!r}: an arm is named arm_0, arm_1, ... (./mde up --arms N)', file=sys.stderr)
        return 2
    try:
        if not args.no_reset:
            from panda_bridge.client import BridgeClient, BridgeUnavailable
            try:
                with BridgeClient(namespace=f'{arm_ns}/panda_bridge', wait_s=5.0) as arm:
                    arm.reset(args.task, args.seed)
                print(f'[plan] scene reset to {args.task} with seed {args.seed}', flush=True)
            except BridgeUnavailable:
                print(f'[plan] no {arm_ns}/panda_bridge/reset_scene (real hardware?): planning from the scene as it is',
                      flush=True)
            except ValueError as exc:
                print(f'[plan] reset refused: {exc}', file=sys.stderr)
                return 2
        with PlannerClient(action=f'{arm_ns}/mde_planner/plan_task') as planner:
            outcome = planner.plan(args.task, method=args.method, models=args.models or [], execute=args.execute,
                                   record=args.record, seed=args.seed, timeout_s=args.timeout, target_rod=args.rod,
                                   open_loop=args.open_loop, max_replans=args.max_replans,
                                   on_feedback=_feedback_printer(out))
    except PlannerUnavailable as exc:
        print(f'\n[plan] {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('\n[plan] interrupted', file=sys.stderr)
        return 130
    out.write('\n')
    if not outcome.accepted or outcome.aborted:
        print(f'[plan] goal {outcome.status or "aborted"}: {outcome.message}', file=sys.stderr)
        return 2
    print(f'[plan] {outcome.status}: {outcome.message}')
    for i, (call, model) in enumerate(zip(outcome.plan, outcome.plan_models), 1):
        print(f'[plan]   {i}. {call}  <- {model}')
    evals = ', '.join(f'{m} {n}' for m, n in outcome.evaluations.items())
    print(f'[plan] plan time {outcome.plan_time_s:.3f} s, {outcome.expansions} expansions, evaluations: {evals} '
          f'({outcome.evaluations_per_s:.1f}/s), cost {outcome.plan_cost:.3f} m')
    if args.execute:
        for i, (call, model, d, dm) in enumerate(zip(outcome.executed, outcome.executed_models, outcome.step_deviations,
                                                     outcome.step_d_max), 1):
            print(f'[plan]   ran {i}. {call}  <- {model}: d {d:.3f} m (d_max {dm:.3f}){"  OVER" if d > dm else ""}')
        for reason in outcome.replan_reasons:
            print(f'[plan]   replanned: {reason}')
        print(f'[plan] goal {"REACHED" if outcome.goal_reached else "NOT reached"}'
              f'{f" after {outcome.replans} replans" if outcome.replans else ""}')
    print(f'[plan] search record: {outcome.search_record}')
    if args.explain and outcome.search_record:
        try:
            doc = load(outcome.search_record)
            print(summarize(doc))
        except (OSError, ValueError) as exc:
            print(f'[plan] cannot read the search record: {exc}', file=sys.stderr)
        else:
            print(f'[plan] search picture: {_search_picture(outcome.search_record, doc)}')
    ok = outcome.plan_found and (outcome.goal_reached or not args.execute)
    return 0 if ok else 1
