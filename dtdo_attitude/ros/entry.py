"""
Entry points of the node executables: SIGINT and SIGTERM are taken before the heavy imports.

``ros2 run dtdo_attitude controller`` (and ``quad_plant_sim``, ``reference``,
``recorder``) calls a function here. It installs a handler that only records
the signal, then imports the node's module (rclpy, numpy and the core: about a
second on a loaded machine) and spins it with :func:`.spinning.run`, which sees
a signal that came early and returns, exit 0, before it builds the node.

Before, a signal in that second met whatever disposition the process had
inherited. With the default one, SIGINT raised a ``KeyboardInterrupt`` from
inside an import (a traceback, exit -2) and SIGTERM killed the process (-15).
A process started with SIGINT ignored (a background job of a script, which
every process started by a backgrounded test run or launch is) ignored an
early SIGINT: it was lost, and the node then flew on, measured at 13 minutes.
The window that is left is the interpreter's own start-up, before this module
runs (tens of milliseconds).

It also sets ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` and
``MKL_NUM_THREADS`` to 1 unless they are set: the nodes' matrices are 9 x 9
at most, and each BLAS library numpy and scipy load otherwise starts a
worker thread that spins after each call, beside the loop. With those
threads, under ``thread_priority`` (SCHED_FIFO), the soak saw one ``eigvals``
of a live parameter check hold the loop for 90 ms; without them (and with the
analysis's cached probe rows) the longest check of the same soak was 5.8 ms.

``python -m dtdo_attitude.ros.entry controller --ros-args ...`` is the same as the
executable (the soak and the tests start the nodes that way).
"""

import importlib
import os
import signal
import sys

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
BLAS_THREADS = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')
NODE_MODULES = {'controller': 'controller_node', 'quad_plant_sim': 'plant_node',
                'reference': 'reference_node', 'recorder': 'recorder_node',
                'px4_bridge': 'px4_bridge'}

NODE_COMMAND = (sys.executable, '-m', 'dtdo_attitude.ros.entry')
"""The command line before an executable's name: ``ros2 run``'s executable, in this Python."""

received = []
"""The stop signals (numbers) that arrived since :func:`take_signals`, in order."""


def _record(signum, frame):
    received.append(signum)


def take_signals():
    """Make SIGINT and SIGTERM only append to :data:`received`; return the previous handlers."""
    return {s: signal.signal(s, _record) for s in STOP_SIGNALS}


def single_threaded_blas(environ=os.environ):
    """Set each of :data:`BLAS_THREADS` to 1 in ``environ`` unless the user set it."""
    for var in BLAS_THREADS:
        environ.setdefault(var, '1')


def launch(name):
    """Take the stop signals, then import the node executable ``name``'s module and run it."""
    if name not in NODE_MODULES:
        raise SystemExit(f'executable: expected one of {sorted(NODE_MODULES)}, got {name!r}')
    take_signals()
    single_threaded_blas()  # before numpy loads its BLAS
    importlib.import_module(f'{__package__}.{NODE_MODULES[name]}').main()


def controller():
    """Run ``dtdo_controller`` (the ``controller`` executable)."""
    launch('controller')


def quad_plant_sim():
    """Run ``quad_plant_sim`` (the ``quad_plant_sim`` executable)."""
    launch('quad_plant_sim')


def reference():
    """Run ``attitude_reference`` (the ``reference`` executable)."""
    launch('reference')


def recorder():
    """Run ``mcap_recorder`` (the ``recorder`` executable)."""
    launch('recorder')


def px4_bridge():
    """Run ``px4_bridge`` (the ``px4_bridge`` executable)."""
    launch('px4_bridge')


if __name__ == '__main__':
    # Run as a script this module is ``__main__``, a copy: spinning reads the real one's list.
    name = sys.argv[1] if len(sys.argv) > 1 and not sys.argv[1].startswith('-') else ''
    importlib.import_module('dtdo_attitude.ros.entry').launch(name)
