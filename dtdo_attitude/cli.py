"""
The ``dtdo`` command.

Subcommands: ``sim`` (a scenario offline), ``stability`` (the linear analysis),
``design`` (gains from physics), ``analyze`` (metrics and figures from a bag),
``replay`` (a bag through the tick), ``bag recover``, ``identify`` (inertia,
motor lag and delay from a bag), ``tune`` (identify, design, check, write the
airframe), ``montecarlo``, ``search`` (gains over a Monte Carlo draw),
``params`` (every parameter) and ``bench`` (benchmarks).

Errors in what the user gave (a bad ``--set``, an unknown scenario key, a
gain outside (-1, 1)) print one line ``dtdo: error: ...`` and exit 2; a
diverged simulation prints one line and exits 3.
"""

import argparse
import json
import os
import sys
import time

from .core.parameters import DISCRETIZATIONS
from .core.exceptions import DtdoError, ParameterError
from .params.table import PLANTS

EXIT_USAGE = 2
EXIT_DIVERGED = 3


def _write_json(text, target):
    if target == '-':
        print(text)
    elif target:
        os.makedirs(os.path.dirname(os.path.abspath(target)), exist_ok=True)
        with open(target, 'w', encoding='utf-8') as fh:
            fh.write(text + '\n')


def _scenario_from_args(args):
    from .params import scenario as sc
    from .params.table import parse_overrides

    overrides = parse_overrides(args.set)
    if getattr(args, 'plant', None):
        overrides['plant'] = args.plant
    if getattr(args, 'discretization', None):
        overrides['discretization'] = args.discretization
    if getattr(args, 'no_observer', False):
        overrides['use_observer'] = False
    if getattr(args, 'duration', None) is not None:
        overrides['duration'] = args.duration
    return sc.load(args.scenario, overrides, getattr(args, 'airframe', None))


def cmd_sim(args):
    """Run one scenario offline; print/write the metrics JSON; plot with --out."""
    from dataclasses import replace

    from .sim.simulate import simulate

    scen = _scenario_from_args(args)
    result = simulate(scen)
    metrics = result.metrics()
    text = metrics.to_json()
    _write_json(text, args.json)
    if args.out:
        from .analysis.report import simulation_figures

        comparison = None
        if scen.gains.use_observer:
            comparison = simulate(replace(scen, gains=replace(scen.gains, use_observer=False)))
        paths = simulation_figures(args.out, result, comparison)
        _write_json(text, os.path.join(args.out, 'metrics.json'))
        if comparison is not None:
            _write_json(comparison.metrics().to_json(),
                        os.path.join(args.out, 'metrics_no_observer.json'))
        print(f'wrote {len(paths)} figures and metrics.json to {args.out}', file=sys.stderr)
    if result.diverged:
        print(f'dtdo sim: {scen.name}: {result.message} (spectral radius '
              f'{result.spectral_radius:.3f})', file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def cmd_stability(args):
    """Print spectral radii (both plant samplings) and the delay margin."""
    from dataclasses import replace

    from .analysis.stability import analyze, delay_margin, lag_ratio_margin, noise_gain

    scen = _scenario_from_args(args)
    rows = {}
    for obs in (True, False):
        g = replace(scen.gains, use_observer=obs)
        rows['with_observer' if obs else 'without_observer'] = {
            'spectral_radius_euler_plant': analyze(scen.model, g, 'euler').spectral_radius,
            'spectral_radius_zoh_plant': analyze(scen.model, g, 'zoh', args.delay,
                                                 scen.inertia_scale).spectral_radius,
            'delay_margin_zoh_plant': delay_margin(scen.model, g, 'zoh'),
            'noise_gain_zoh_plant': noise_gain(scen.model, g, 'zoh', args.delay)[0],
            'lag_ratio_margin_zoh_plant': lag_ratio_margin(scen.model, g, 'zoh', args.delay),
        }
    report = {'a1': scen.gains.a1, 'zeta': scen.gains.zeta,
              'discretization': scen.gains.discretization, 'input_delay': args.delay,
              'motor_time_constant': scen.model.motor_time_constant,
              'lag_compensation': scen.gains.lag_compensation, **rows}
    if args.json:
        _write_json(json.dumps(report, indent=2, default=str), args.json)
        return 0
    print(f'a1 = {list(scen.gains.a1)}, zeta = {list(scen.gains.zeta)}, '
          f'discretization = {scen.gains.discretization}, input delay = {args.delay:g} T0, '
          f'motor time constant = {scen.model.motor_time_constant:g} s, '
          f'observer.bandwidth = {scen.gains.observer_bandwidth:g} Hz')
    print(f'{"":18s} {"rho(euler plant)":>17s} {"rho(zoh plant)":>15s} '
          f'{"delay margin":>13s} {"noise gain":>11s} {"true/model lag ratio":>22s}')
    for name, r in rows.items():
        lo, hi = r['lag_ratio_margin_zoh_plant']
        lag = 'n/a (no lag)' if lo != lo else f'[{lo:.3g}, {hi:.3g}]'
        print(f'{name:18s} {r["spectral_radius_euler_plant"]:17.4f} '
              f'{r["spectral_radius_zoh_plant"]:15.4f} '
              f'{r["delay_margin_zoh_plant"]:10.3f} T0 {r["noise_gain_zoh_plant"]:11.3f} '
              f'{lag:>22s}')
    return 0


def cmd_design(args):
    """Print the ``gains: auto`` design of a vehicle and its margins."""
    from .params import scenario as sc
    from .params.nodes import controller_defaults
    from .params.table import parse_overrides, resolve

    values = controller_defaults()
    if args.airframe:
        values.update(sc.load_airframe(args.airframe))
    values.update(parse_overrides(args.set))
    values = resolve(values)
    d = sc.design_of({**values, 'gains': 'auto'})
    if args.json:
        from .analysis.design import describe
        _write_json(json.dumps(describe(d), indent=2), args.json)
        return 0
    what = args.airframe or 'the node\'s default model'
    print(f'{what}: {d.summary()}')
    print(f'every uncertainty at its worst at once (not designed for): spectral radius '
          f'{d.joint_radius:.3f} ({d.joint_case})')
    if not d.robust:
        print('no candidate is stable on every plant of the box: this is the most robust one',
              file=sys.stderr)
    return 0


def cmd_analyze(args):
    """Metrics JSON and figures from a recorded bag."""
    from .bags import analyze as analysis

    run = analysis.load(args.bag, args.namespace)
    if run.truncated:
        print(f'dtdo analyze: {args.bag} is truncated (analysed every complete chunk); '
              f'`dtdo bag recover {args.bag}` rewrites it as a complete MCAP that rosbags and '
              f'mcap open', file=sys.stderr)
    if run.missing:
        print(f'dtdo analyze: not in the bag (skipped): {", ".join(run.missing)}',
              file=sys.stderr)
    metrics = analysis.compute_metrics(run, args.fault_time)
    _write_json(metrics.to_json(), args.json)
    if args.out:
        paths = analysis.figures(run, args.out, metrics.fault_time)
        _write_json(metrics.to_json(), os.path.join(args.out, 'metrics.json'))
        print(f'wrote {len(paths)} figures and metrics.json to {args.out}', file=sys.stderr)
    return EXIT_DIVERGED if metrics.diverged else 0


def cmd_replay(args):
    """Recompute the recorded torques with the current (or --set) controller."""
    from .params.table import parse_overrides
    from .bags.replay import replay

    result = replay(args.bag, parse_overrides(args.set), args.namespace)
    dev = result.max_deviation
    print(f'replayed {result.ticks} ticks ({result.flying_ticks} flying): max |torque '
          f'deviation| roll {dev[0]:.3e}, pitch {dev[1]:.3e}, yaw {dev[2]:.3e} N m '
          f'(tolerance {args.tolerance:g})')
    if not result.within(args.tolerance):
        print('dtdo replay: FAILED: the controller no longer reproduces this recording',
              file=sys.stderr)
        return 1
    return 0


def cmd_bag(args):
    """Bag tools: ``recover`` rewrites a truncated bag into a complete one."""
    from .bags.recover import recover

    result = recover(args.bag, args.out)
    total = sum(result.messages.values())
    print(f'recovered {total} messages on {len(result.messages)} topics into {result.output}'
          + ('' if result.truncated else ' (the input was complete)'))
    return 0


def cmd_montecarlo(args):
    """Success rate and error percentiles per controller over random draws."""
    from .bench import montecarlo as mc

    names = args.controller or list(mc.NAMES)
    from .bench.benchmark import STREAM, tuned_gains

    vehicle = getattr(args, 'airframe', None) or 'paper'
    # The vehicle's own tuning; through the streams, its tuning through its stream where
    # the benchmark has one.
    gains = (args.sensors and tuned_gains(vehicle + STREAM)) or tuned_gains(vehicle)
    out = []
    for name in names:
        res = mc.run(name, args.runs, args.seed, gains.get(name), args.duration,
                     args.batch_size, args.scheduler, args.workers, args.airframe,
                     sensors=args.sensors)
        out.append(mc.summary(res))
    _write_json(json.dumps(out, indent=2), args.json)
    return 0


def _print_identification(res, source):
    print(f'{source}: imu at {res.imu_rate:.0f} Hz')
    for i, key in enumerate(('ixx', 'iyy', 'izz')):
        if res.identified[i]:
            lo, hi = res.inertia_ci[i]
            print(f'  {key:<20} {res.inertia[i]:.5g} kg m^2   95% [{lo:.5g}, {hi:.5g}]  '
                  f'({res.rows[i]} samples, residual {res.residual_rms[i]:.2g} rad/s)')
        else:
            print(f'  {key:<20} not identified: {res.notes[i]}')
    for name, value, ci, unit in (('motor_time_constant', res.motor_time_constant,
                                   res.motor_time_constant_ci, 's'),
                                  ('input_delay', res.input_delay, res.input_delay_ci, 's')):
        print(f'  {name:<20} {1e3 * value:.2f} ms   95% [{1e3 * ci[0]:.2f}, '
              f'{1e3 * ci[1]:.2f}] ms')
    damping = res.as_json()['damping']
    if any(v is not None for v in damping.values()):
        print('  damping              ' + ', '.join(
            f'{axis} {v:.3g}' for axis, v in damping.items() if v is not None) + ' N m s/rad')
        if res.extra.get('damping_at_zero'):
            print(f'  note: damping held at 0 on {", ".join(res.extra["damping_at_zero"])}: '
                  'the free fit would give a negative one, which is not the air (the bag\'s '
                  'timing or noise); those axes are the fit without damping')
    where = {'arrival': "arrival (median, the recorder's receive time)",
             'applied': "the plant applying it (median, its applied_torque)"}
    if res.extra.get('command_time') in where:
        after = 1e3 * res.extra['delay_after_arrival']
        print(f'  input_delay = {1e3 * res.extra["transport_median"]:.2f} ms stamp to '
              f'{where[res.extra["command_time"]]} + {after:.2f} ms after it')
    if res.extra.get('actuator'):
        print(f'  actuator model: {res.extra["actuator"]}')
    if res.extra.get('note'):
        print(f'  note: {res.extra["note"]}')


def _write_text(text, path):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as fh:
        fh.write(text)


def cmd_identify(args):
    """Identify inertia, motor time constant and input delay from a bag."""
    from .bags.identify import airframe_text
    from .bench.identify import identify_bag

    res, flight = identify_bag(args.bag, args.namespace, args.damping)
    if args.json != '-':
        _print_identification(res, args.bag)
    if args.json:
        _write_json(json.dumps(res.as_json(), indent=2), args.json)
    if args.out_airframe:
        _write_text(airframe_text(res, flight.values, args.bag), args.out_airframe)
        if args.json != '-':
            print(f'airframe written: {args.out_airframe}')
    return 0


def cmd_tune(args):
    """Identify a bag's vehicle, design its gains, check them; write the airframe file."""
    from .bags.identify import airframe_text
    from .bench.identify import identify_bag, tune

    res, flight = identify_bag(args.bag, args.namespace, args.damping)
    check = tune(res, flight)
    if args.json != '-':
        _print_identification(res, args.bag)
        print(check.summary())
    if args.json:
        _write_json(json.dumps({**res.as_json(), 'check': check.as_json()}, indent=2),
                    args.json)
    if not check.passed:
        print(f'dtdo: error: tune: {check.reason}; no airframe written', file=sys.stderr)
        return 1
    if args.out:
        _write_text(airframe_text(res, flight.values, args.bag, check), args.out)
        if args.json != '-':
            print(f'airframe written: {args.out} (fly it: controller --ros-args '
                  f'--params-file {args.out})')
    return 0


def cmd_search(args):
    """Search one controller's gains over a Monte Carlo scenario distribution."""
    from .bench import montecarlo as mc

    best, score = mc.tune(args.controller, args.runs, args.budget, args.seed, args.duration)
    _write_json(json.dumps({'controller': args.controller, 'gains': best,
                            'median_post_fault_rms': score}, indent=2), args.json)
    return 0 if best is not None else 1


def _identify_flight(root):
    """Record the identification flight over DDS and identify it (``dtdo bench identify``)."""
    import random

    from .bench.identify import airframe_yaml, identify_bag, ros_args
    from .ros.ros_bench import record_flight

    folder = os.path.join(root, 'build', 'identify_flight')
    os.makedirs(folder, exist_ok=True)
    vehicle = os.path.join(folder, 'vehicle.yaml')
    _write_text(airframe_yaml(), vehicle)
    bag = os.path.join(folder, 'bag')
    if os.path.exists(bag):
        import shutil
        shutil.rmtree(bag)
    codes = record_flight(190 + random.randrange(10), bag, *ros_args(vehicle))
    res, _ = identify_bag(bag)
    return {'exit_codes': codes, **res.as_json()}


def _rotorpy_flight(root):
    """
    Identify RotorPy's crazyflie over DDS, tune from the bag, fly the tune on RotorPy.

    Returns the identification, the tune's check and the post-fault RMS of the tuned
    file and of the crazyflie's own file, both flown on RotorPy (``dtdo bench identify``).
    """
    import functools
    import random

    from .bench.identify import rotorpy_check
    from .ros.ros_bench import record_flight

    r = rotorpy_check(os.path.join(root, 'build', 'identify_rotorpy'),
                      os.path.join(root, 'config', 'airframes', 'crazyflie.yaml'),
                      functools.partial(record_flight, 200 + random.randrange(10)))
    out = {'exit_codes': r.exit_codes, **r.plain.as_json(), 'tune_passed': bool(r.check.passed),
           'tune_reason': r.check.reason, 'with_damping': r.damped.as_json()}
    if r.check.passed:
        out['true_file_rms'] = r.own_rms.tolist()
        out['tuned_file_rms'] = r.tuned_rms.tolist()
    return out


def cmd_bench(args):
    """Run a benchmark and print its figures (percentiles, ratios) as JSON."""
    if args.what == 'core':
        from .bench.perf import run_core_bench
        result = run_core_bench(repeats=args.repeats)
    elif args.what == 'analysis':
        from .bench.perf import run_analysis_bench
        fixture = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                               'test', 'fixtures', 'demo_bag')
        result = run_analysis_bench(args.minutes, args.source or fixture)
    elif args.what == 'bagwriter':
        from .bench.perf import run_bagwriter_bench
        result = run_bagwriter_bench(args.source, args.count)
    elif args.what == 'rigid':
        from .bench.perf import run_rigid_bench
        result = run_rigid_bench(runs=args.runs)
    elif args.what == 'controllers':
        from .bench.benchmark import regenerate
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        results = regenerate(args.root or root, seed=args.seed)
        from .bench.benchmark import goals
        result = {'goals': [{'goal': g, 'met': ok} for g, ok in goals(results)],
                  'written': os.path.join(args.root or root, 'BENCHMARKS.md')}
    elif args.what == 'identify':
        from .bench.identify import readme_table, regenerate
        root = args.root or os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        result = regenerate(root, seeds=args.seeds_identify, ros=_identify_flight(root),
                            rotorpy=_rotorpy_flight(root))
        result = {'summary': result['summary'], 'readme_table': readme_table(result),
                  'written': os.path.join(root, 'docs', 'identify.md')}
    elif args.what == 'montecarlo':
        from .bench.montecarlo import regenerate
        root = args.root or os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        out = regenerate(root, runs=args.runs_montecarlo)
        keys = ('controller', 'sensors', 'success_rate', 'success_interval_95')
        result = {'rows': [{k: r[k] for k in keys} for r in out['rows']],
                  'written': os.path.join(root, 'docs', 'montecarlo.md')}
    elif args.what == 'timing':
        from .bench.timing import regenerate, summary_line
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        results = regenerate(args.root or root, seed=args.seed)
        result = {'summary': summary_line(results), 'seconds': results['seconds'],
                  'written': os.path.join(args.root or root, 'docs', 'timing.md')}
    elif args.what == 'px4':
        from .ros.px4_sitl import run_px4_bench
        if not args.px4:
            raise ParameterError('bench px4: --px4 DIR is required (a PX4 SITL build and '
                                 'agent, docs/px4.md)')
        extra = tuple(a for v in args.controller_param for a in ('-p', v))
        result = run_px4_bench(args.px4, controller_args=extra, record=args.record,
                               params_file=args.params_file, native=not args.no_native)
        if args.save:
            from .bench import sitl
            from .bench.benchmark import rerender
            root = args.root or os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
            sitl.record(root, result, time.strftime('%Y-%m-%d'), sitl.machine(),
                        sitl.commit(root))
            rerender(root)
            result['saved'] = os.path.join(root, sitl.FILE)
    elif args.what == 'twins':
        from .bench.benchmark import record_twins
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        result = record_twins(args.root or root)
    elif args.what == 'ros':
        from .ros.ros_bench import run_ros_bench
        result = run_ros_bench(args.seconds)
    elif args.what == 'soak':
        from .ros.soak import run_soak
        result = run_soak(60.0 * args.minutes, seed=args.seed,
                          thread_priority=args.thread_priority)
    elif args.what == 'observer':
        from .bench.benchmark import observer_tradeoff
        result = observer_tradeoff()
    elif args.what == 'flood':
        from .ros.ros_bench import run_flood_bench
        result = run_flood_bench(args.rate, args.seconds, args.thread_priority)
    elif args.what == 'plant':
        from .ros.ros_bench import run_plant_cpu_bench
        result = run_plant_cpu_bench(seconds=min(args.seconds, 20.0))
    elif args.what == 'airframes':
        from .ros.ros_bench import run_airframes_bench
        result = run_airframes_bench(seconds=min(args.seconds, 12.0))
    else:
        from .ros.ros_bench import run_recorder_bench
        result = run_recorder_bench(args.seconds)
    print(json.dumps(result, indent=2))
    return 0


def _show(value):
    return str(list(value) if isinstance(value, tuple) else value)


def cmd_params(args):
    """List every parameter: the paper's default, the controller node's, and node-only ones."""
    from .params.nodes import CONTROLLER_NODE_DEFAULTS, NODES
    from .params.table import ALL_PARAMETERS, CONTROLLER_PARAMETERS

    core = {p.name for p in CONTROLLER_PARAMETERS}
    print('# Core and scenario parameters (config/scenarios/*.yaml, --set, ROS). '
          '"node" is the controller node\'s default; * marks where it differs from the paper.')
    print(f'{"name":26s} {"paper default":28s} {"node default":22s} description')
    for spec in ALL_PARAMETERS.values():
        node = ''
        if spec.name in core:
            value = CONTROLLER_NODE_DEFAULTS.get(spec.name, spec.default)
            node = _show(value) + (' *' if value != spec.default else '')
        print(f'{spec.name:26s} {_show(spec.default):28s} {node:22s} {spec.description}')
    for exe, (node_name, specs, overrides) in NODES.items():
        own = [s for s in specs if ALL_PARAMETERS.get(s.name) is not s]
        shared = [s.name for s in specs if ALL_PARAMETERS.get(s.name) is s]
        print(f'\n# {exe} (node {node_name}): its own parameters'
              + (f'; it also declares {len(shared)} of the table above' if shared else ''))
        for spec in own:
            print(f'{spec.name:26s} {_show(overrides.get(spec.name, spec.default)):28s} '
                  f'{"":22s} {spec.description}')
        for name, value in overrides.items():
            if name in ALL_PARAMETERS and exe != 'controller':
                print(f'{name:26s} {_show(value):28s} {"":22s} (this node\'s default)')
    return 0


def build_parser():
    """Return the argument parser of ``dtdo``."""
    p = argparse.ArgumentParser(prog='dtdo', description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest='command', required=True)

    def scenario_args(sp):
        sp.add_argument('--scenario', default='paper',
                        help='shipped scenario name or YAML path (default: paper)')
        sp.add_argument('--airframe', help='shipped airframe name (config/airframes) or YAML '
                        'path: its values replace the scenario\'s')
        sp.add_argument('--plant', choices=PLANTS)
        sp.add_argument('--discretization', choices=DISCRETIZATIONS)
        sp.add_argument('--no-observer', action='store_true',
                        help="the paper's comparison run (D_hat = 0)")
        sp.add_argument('--set', action='append', metavar='NAME=VALUE', default=[],
                        help='override a parameter, e.g. --set a1=0.1 --set fault.type=stuck')

    s = sub.add_parser('sim', help='run a scenario offline, write metrics JSON and figures')
    scenario_args(s)
    s.add_argument('--duration', type=float)
    s.add_argument('--out', help='folder for figures and metrics.json')
    s.add_argument('--json', default='-', help="metrics JSON path, '-' for stdout (default)")
    s.set_defaults(func=cmd_sim)

    s = sub.add_parser('stability', help='spectral radius, delay margin and noise gain')
    scenario_args(s)
    s.add_argument('--delay', type=float, default=0.0, help='input delay in units of T0')
    s.add_argument('--json', help="write the figures as JSON ('-' for stdout)")
    s.set_defaults(func=cmd_stability)

    s = sub.add_parser('design', help="gains from the vehicle's physics (gains: auto) and "
                       'their margins')
    s.add_argument('--airframe', help='shipped airframe name or YAML path (default: the '
                   "node's defaults)")
    s.add_argument('--set', action='append', metavar='NAME=VALUE', default=[],
                   help='physics to change, e.g. --set model.motor_time_constant=0.04')
    s.add_argument('--json', help="write the design as JSON ('-' for stdout)")
    s.set_defaults(func=cmd_design)

    s = sub.add_parser('analyze', help='metrics JSON and figures from a recorded bag')
    s.add_argument('bag', help='bag directory or .mcap file')
    s.add_argument('--out', help='folder for figures and metrics.json')
    s.add_argument('--json', default='-', help="metrics JSON path, '-' for stdout (default)")
    s.add_argument('--fault-time', type=float, help='fault onset (s from the reference start)')
    s.add_argument('--namespace', default='', help='vehicle namespace, e.g. /uav1')
    s.set_defaults(func=cmd_analyze)

    s = sub.add_parser('replay', help='re-run a bag through the controller and compare torques')
    s.add_argument('bag', help='bag directory or .mcap file')
    s.add_argument('--tolerance', type=float, default=1e-9, help='max torque deviation (N m)')
    s.add_argument('--set', action='append', metavar='NAME=VALUE', default=[],
                   help='controller parameter to change for the re-run')
    s.add_argument('--namespace', default='', help='vehicle namespace, e.g. /uav1')
    s.set_defaults(func=cmd_replay)

    s = sub.add_parser('bag', help='bag tools: recover a truncated bag')
    s.add_argument('action', choices=('recover',))
    s.add_argument('bag', help='bag directory or .mcap file')
    s.add_argument('--out', help='bag directory to write (default <bag>_recovered)')
    s.set_defaults(func=cmd_bag)

    s = sub.add_parser('montecarlo', help='random fault/noise/delay/inertia draws per controller')
    s.add_argument('--runs', type=int, default=1000)
    s.add_argument('--seed', type=int, default=0)
    s.add_argument('--duration', type=float, default=20.0)
    s.add_argument('--controller', action='append',
                   choices=('dtdo', 'dtdo_q', 'dtdo_none', 'pid', 'indi', 'ladrc',
                            'dtdo_default'),
                   help='repeatable; default: all (benchmark-tuned gains, dtdo_default = ROS)')
    s.add_argument('--airframe', help='fly a shipped airframe (config/airframes) instead of '
                   "the paper's model; fault sizes scale to its command limit")
    s.add_argument('--sensors', action='store_true', help="measure through real Imu streams "
                   "(PX4's 100 Hz odometry, a 250 Hz Imu: jitter, drops) with BMI088 noise")
    s.add_argument('--batch-size', type=int, default=500)
    s.add_argument('--workers', type=int, default=2, help='local processes')
    s.add_argument('--scheduler', help='Dask scheduler address (tcp://host:8786)')
    s.add_argument('--json', default='-')
    s.set_defaults(func=cmd_montecarlo)

    s = sub.add_parser('identify', help='inertia, motor time constant and input delay from a '
                       'bag (fly with sysid.amplitude > 0)')
    s.add_argument('bag', help='bag directory or .mcap file')
    s.add_argument('--json', help="write the estimates as JSON ('-' for stdout only)")
    s.add_argument('--out-airframe', help='write an airframe file with the identified physics')
    s.add_argument('--namespace', default='', help='vehicle namespace, e.g. /uav1')
    s.add_argument('--damping', action='store_true', help='fit a rate damping per axis too '
                   '(rotor drag large against the inertia: small vehicles); wider intervals')
    s.set_defaults(func=cmd_identify)

    s = sub.add_parser('tune', help='identify a bag, design the gains, check them before they '
                       'fly, write the airframe file')
    s.add_argument('bag', help='bag directory or .mcap file')
    s.add_argument('--out', help='airframe file to write when the check passes')
    s.add_argument('--json', help="write estimates and check as JSON ('-' for stdout only)")
    s.add_argument('--namespace', default='', help='vehicle namespace, e.g. /uav1')
    s.add_argument('--damping', action='store_true', help='as for identify')
    s.set_defaults(func=cmd_tune)

    s = sub.add_parser('search', help='search gains over a Monte Carlo scenario distribution')
    s.add_argument('--controller', default='dtdo', choices=('dtdo', 'dtdo_q', 'dtdo_none',
                                                            'pid', 'indi', 'ladrc'))
    s.add_argument('--runs', type=int, default=64, help='draws every candidate flies')
    s.add_argument('--budget', type=int, default=16, help='candidate gain sets')
    s.add_argument('--seed', type=int, default=0)
    s.add_argument('--duration', type=float, default=20.0)
    s.add_argument('--json', default='-')
    s.set_defaults(func=cmd_search)

    s = sub.add_parser('params', help='list parameter names, defaults and descriptions')
    s.set_defaults(func=cmd_params)

    s = sub.add_parser('bench', help='benchmarks: core | controllers | ros | recorder | analysis '
                       '| airframes | soak | flood | observer | bagwriter | rigid | plant '
                       '| twins | timing | identify | montecarlo | px4')
    s.add_argument('what', nargs='?', default='core',
                   choices=('core', 'controllers', 'ros', 'recorder', 'analysis', 'airframes',
                            'soak', 'flood', 'observer', 'bagwriter', 'rigid', 'plant',
                            'twins', 'timing', 'identify', 'montecarlo', 'px4'))
    s.add_argument('--root', help='controllers, twins, timing: where the generated files go')
    s.add_argument('--px4', help='px4: the folder of a PX4 SITL build and agent (docs/px4.md)')
    s.add_argument('--record', help='px4: record the flight to this bag directory')
    s.add_argument('--save', action='store_true',
                   help='px4: add the run to benchmarks/px4_sitl.json and re-render '
                        'BENCHMARKS.md')
    s.add_argument('--no-native', action='store_true',
                   help="px4: skip the flight of PX4's own attitude controller")
    s.add_argument('--params-file', dest='params_file',
                   help="px4: the controller's parameters file (default "
                        'config/airframes/px4_sih.yaml, config/px4/offboard.yaml and '
                        'config/px4/sih.yaml)')
    s.add_argument('-p', '--controller-param', action='append', default=[],
                   dest='controller_param', metavar='NAME:=VALUE',
                   help="px4: one more controller parameter (repeatable), as after ros2 run's -p")
    s.add_argument('--seeds-identify', type=int, default=20, dest='seeds_identify',
                   help='identify: flights per Imu rate')
    s.add_argument('--runs-montecarlo', type=int, default=1000, dest='runs_montecarlo',
                   help='montecarlo: draws per controller')
    s.add_argument('--seed', type=int, default=1,
                   help='controllers: tuning and noise seed; timing: the Imu timing draws')
    s.add_argument('--repeats', type=int, default=20000, help='core: controller steps timed')
    s.add_argument('--seconds', type=float, default=60.0,
                   help='ros/recorder/flood: run length; plant: each measurement (at most 20)')
    s.add_argument('--rate', type=float, default=10000.0, help='flood: Imu messages per second')
    s.add_argument('--minutes', type=float, default=10.0,
                   help='analysis: bag length; soak: how long')
    s.add_argument('--thread-priority', type=int, default=0,
                   help="soak, flood: the controller's thread_priority (SCHED_FIFO 1-99; 0 "
                        'normal)')
    s.add_argument('--source', help='analysis, bagwriter: bag whose messages are replicated')
    s.add_argument('--count', type=int, default=100_000, help='bagwriter: messages written')
    s.add_argument('--runs', type=int, default=10_000, help='rigid: batch runs (2 s each)')
    s.set_defaults(func=cmd_bench)
    return p


def main(argv=None):
    """Entry point of ``dtdo``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except DtdoError as exc:
        print(f'dtdo: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except (ValueError, TypeError) as exc:
        print(f'dtdo: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # `dtdo params | head`: the reader has what it wanted
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes at exit
        return 0


if __name__ == '__main__':
    sys.exit(main())
