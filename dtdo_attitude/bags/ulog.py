r"""
PX4's own log (ULog): SIH's ground-truth attitude, and PX4's estimate against it.

PX4 SITL logs from arming to disarming (``SDLOG_MODE`` 0) into
``rootfs/log/DATE/TIME.ulg``, and on SITL its logger adds SIH's
``vehicle_attitude_groundtruth`` (every 10 ms) to PX4's estimate
``vehicle_attitude`` (``src/modules/logger/logged_topics.cpp``). Both carry
``timestamp_sample`` on PX4's clock, the clock ``vehicle_odometry`` is stamped
with, so the truth can be read at the instant of every odometry sample a pilot
flew on.

The attitude is a unit quaternion :math:`q = (w, x, y, z)` of the FRD body in
NED; between two logged samples it is the spherical interpolation
(:class:`scipy.spatial.transform.Slerp`).

References
----------
PX4 ULog file format, https://docs.px4.io/main/en/dev_log/ulog_file_format ;
``src/modules/simulation/simulator_sih/sih.cpp`` (``publish_ground_truth``).

"""

import glob
import os
from dataclasses import dataclass

import numpy as np

from ..core.exceptions import BagError

GROUND_TRUTH = 'vehicle_attitude_groundtruth'
ESTIMATE = 'vehicle_attitude'


@dataclass(frozen=True)
class AttitudeSeries:
    """
    One logged attitude topic.

    Attributes
    ----------
    topic : str
    t_us : numpy.ndarray
        ``timestamp_sample`` (PX4's clock, µs), increasing.
    q : numpy.ndarray
        (n, 4) unit quaternions (w, x, y, z): FRD body to NED.

    """

    topic: str
    t_us: np.ndarray
    q: np.ndarray

    def at(self, t_us):
        """
        Return the attitude at the instants ``t_us`` ((m, 4), w x y z); NaN outside the log.

        Spherical interpolation between the logged samples around each instant.
        """
        from scipy.spatial.transform import Rotation, Slerp

        t = np.asarray(t_us, dtype=float)
        out = np.full((t.size, 4), np.nan)
        inside = (t >= self.t_us[0]) & (t <= self.t_us[-1])
        if inside.any():
            xyzw = Slerp(self.t_us, Rotation.from_quat(self.q[:, [1, 2, 3, 0]]))(
                t[inside]).as_quat()
            out[inside] = xyzw[:, [3, 0, 1, 2]]
        return out


def newest_log(rootfs):
    """Return the newest ``log/*/*.ulg`` under a PX4 SITL ``rootfs``, or None."""
    logs = glob.glob(os.path.join(rootfs, 'log', '*', '*.ulg'))
    return max(logs, key=os.path.getmtime) if logs else None


def read_attitudes(path, topics=(GROUND_TRUTH, ESTIMATE)):
    """
    Return ``{topic: AttitudeSeries}`` of a ULog file's attitude topics.

    Raises
    ------
    BagError
        If the file cannot be read as a ULog, or a topic is missing (PX4 logs
        the ground truth only on SITL or with ``SYS_HITL``), naming the file and
        the topics it has.

    """
    from pyulog import ULog

    path = os.fspath(path)
    try:
        log = ULog(path, list(topics))
    except Exception as exc:  # pyulog raises what its parser meets: name the file instead
        raise BagError(f'{path}: not a readable ULog file ({exc})') from None
    found = {d.name: d for d in log.data_list if d.multi_id == 0}
    missing = [t for t in topics if t not in found]
    if missing:
        raise BagError(f'{path}: no {missing} logged (it has {sorted(found)}; PX4 logs '
                       f'{GROUND_TRUTH} on SITL or with SYS_HITL)')
    out = {}
    for topic in topics:
        data = found[topic].data
        t = np.asarray(data['timestamp_sample'], dtype=float)
        q = np.column_stack([data[f'q[{i}]'] for i in range(4)]).astype(float)
        order = np.argsort(t, kind='stable')
        t, q = t[order], q[order]
        keep = np.concatenate(([True], np.diff(t) > 0.0))  # one sample per instant
        out[topic] = AttitudeSeries(topic, t[keep], q[keep])
    return out


__all__ = ['ESTIMATE', 'GROUND_TRUTH', 'AttitudeSeries', 'newest_log', 'read_attitudes']
