"""chisel_bringup: what starts the chisel graph.

It owns the component container (``container``: the four nodes and the
recorder composed in one process under one executor, realtime), the graph
runner that starts, supervises and stops the node processes (``graph``), the
graph split over two network namespaces (``netns``), the timing benchmark and
its floor (``bench``; ``floor``, the floor's nodes; ``floor_run``, its
processes), the long-run watch (``soak``), and the installed configuration
(``share/chisel_bringup/config``). docs/graph.md.
"""
