"""One ``main()`` for every node: init, spin with the EventsExecutor, clean shutdown."""

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor


def run(node_factory, args=None, on_exit=None):
    """
    Create the node, spin it until SIGINT/SIGTERM, then tidy up (jazzy demo_nodes_py style).

    The EventsExecutor is several times cheaper per callback than the
    SingleThreadedExecutor (measured in the README); ``spin_once`` with a
    timeout returns to Python regularly so the shutdown that rclpy's signal
    handler triggers is seen at once. ``on_exit(node)`` runs before the node
    is destroyed (the recorder closes its bag there).
    """
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        executor = EventsExecutor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
