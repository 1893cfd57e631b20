"""
The recorder's parameter snapshots: every node's parameters in the bag, whenever it started.

``/parameter_events`` is volatile: a node that declared its parameters before
the recorder's subscription matched (started earlier, or a few milliseconds
too soon in the same process) leaves no trace of them in the bag, and the
analysis and replay would read defaults instead. For each node that appears
in the graph, the recorder asks ``list_parameters`` and ``get_parameters``
once and writes the answer to ``/parameter_events`` as a ParameterEvent of
``new_parameters`` from that node, stamped when it was received. A node
without the parameter services (a PX4 uXRCE-DDS bridge) is asked again on the
next looks, up to ``TRIES`` times, then left out.
"""

from rcl_interfaces.msg import Parameter, ParameterEvent
from rcl_interfaces.srv import GetParameters, ListParameters

TRIES = 20


class ParameterSnapshots:
    """Snapshot the parameters of nodes as they appear; ``write(event)`` stores one."""

    def __init__(self, node, write):
        self.node, self.write = node, write
        self._tries, self._done, self._clients, self._retired = {}, set(), {}, []

    def poll(self):
        """Look at the graph once: ask every node not yet snapshotted."""
        for client in self._retired:  # not from inside the client's own callback
            self.node.destroy_client(client)
        self._retired = []
        me = self.node.get_fully_qualified_name()
        for name, ns in self.node.get_node_names_and_namespaces():
            fqn = (ns.rstrip('/') + '/' + name) if ns != '/' else '/' + name
            if fqn == me or fqn in self._done or fqn in self._clients:
                continue
            tries = self._tries.get(fqn, 0)
            if tries >= TRIES:
                continue
            self._tries[fqn] = tries + 1
            lister = self.node.create_client(ListParameters, f'{fqn}/list_parameters')
            if not lister.service_is_ready():
                self.node.destroy_client(lister)
                continue
            getter = self.node.create_client(GetParameters, f'{fqn}/get_parameters')
            self._clients[fqn] = (lister, getter)
            lister.call_async(ListParameters.Request()).add_done_callback(
                lambda fut, fqn=fqn: self._listed(fqn, fut))

    def _listed(self, fqn, future):
        lister, getter = self._clients[fqn]
        result = future.result()
        if result is None or not getter.service_is_ready():
            self._forget(fqn)
            return
        names = list(result.result.names)
        request = GetParameters.Request(names=names)
        getter.call_async(request).add_done_callback(
            lambda fut: self._got(fqn, names, fut))

    def _got(self, fqn, names, future):
        result = future.result()
        self._forget(fqn)
        if result is None or len(result.values) != len(names):
            return
        self._done.add(fqn)
        event = ParameterEvent(stamp=self.node.get_clock().now().to_msg(), node=fqn)
        event.new_parameters = [Parameter(name=n, value=v) for n, v in zip(names, result.values)]
        self.write(event)

    def _forget(self, fqn):
        self._retired.extend(self._clients.pop(fqn, ()))
