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
TIMESYNC = 'timesync_status'
DDS = 2  # timesync_status.SOURCE_PROTOCOL_DDS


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


@dataclass(frozen=True)
class Px4Log:
    """
    What a SITL flight's log holds for judging it: truth, estimate, clock offsets.

    Attributes
    ----------
    truth, estimate : AttitudeSeries
        SIH's ground truth and PX4's estimate.
    sync_t_us, sync_offset_us : numpy.ndarray
        When (PX4's clock) the DDS time synchronization's offset took each value,
        and the value (``estimated_offset``, µs); empty without synchronization.

    """

    path: str
    truth: AttitudeSeries
    estimate: AttitudeSeries
    sync_t_us: np.ndarray
    sync_offset_us: np.ndarray

    def px4_clock(self, stamps_us):
        """
        Return PX4's clock (µs) of stamps sent over uXRCE-DDS (the agent's clock, µs).

        :math:`t = s + o(t)`, :math:`o` the offset in force at :math:`t` (the
        last logged at or before it; the first before that), by two fixed-point
        steps (the offset moves by milliseconds over seconds).
        """
        s = np.asarray(stamps_us, dtype=float)
        if not self.sync_t_us.size:
            return s
        t = s + self.sync_offset_us[0]
        for _ in range(2):
            i = np.clip(np.searchsorted(self.sync_t_us, t, side='right') - 1, 0, None)
            t = s + self.sync_offset_us[i]
        return t


def read_px4_log(path):
    """
    Return the :class:`Px4Log` of a PX4 SITL flight's ULog file (one pass over it).

    Raises
    ------
    BagError
        As :func:`read_attitudes`.

    """
    found = _datasets(path, (GROUND_TRUTH, ESTIMATE), optional=(TIMESYNC,))
    t, off = np.empty(0), np.empty(0)
    if TIMESYNC in found:
        data = found[TIMESYNC].data
        dds = np.asarray(data['source_protocol']) == DDS
        t = np.asarray(data['timestamp'], dtype=float)[dds]
        off = np.asarray(data['estimated_offset'], dtype=float)[dds]
    return Px4Log(os.fspath(path), _series(GROUND_TRUTH, found), _series(ESTIMATE, found), t,
                  off)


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
    found = _datasets(path, topics)
    return {topic: _series(topic, found) for topic in topics}


def _datasets(path, topics, optional=()):
    """Return the parsed datasets (instance 0) of ``topics``, and of ``optional`` if logged."""
    from pyulog import ULog

    path = os.fspath(path)
    try:
        log = ULog(path, [*topics, *optional])
    except Exception as exc:  # pyulog raises what its parser meets: name the file instead
        raise BagError(f'{path}: not a readable ULog file ({exc})') from None
    found = {d.name: d for d in log.data_list if d.multi_id == 0}
    missing = [t for t in topics if t not in found]
    if missing:
        raise BagError(f'{path}: no {missing} logged (it has {sorted(found)}; PX4 logs '
                       f'{GROUND_TRUTH} on SITL or with SYS_HITL)')
    return found


def _series(topic, found):
    """Return the :class:`AttitudeSeries` of one parsed topic: by time, one sample per instant."""
    data = found[topic].data
    t = np.asarray(data['timestamp_sample'], dtype=float)
    q = np.column_stack([data[f'q[{i}]'] for i in range(4)]).astype(float)
    order = np.argsort(t, kind='stable')
    t, q = t[order], q[order]
    keep = np.concatenate(([True], np.diff(t) > 0.0))
    return AttitudeSeries(topic, t[keep], q[keep])


__all__ = ['ESTIMATE', 'GROUND_TRUTH', 'TIMESYNC', 'AttitudeSeries', 'Px4Log', 'newest_log',
           'read_attitudes', 'read_px4_log']
