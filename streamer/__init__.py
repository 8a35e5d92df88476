"""mocap-stream: Miura 2022's motion intensity and complexity, offline and on live streams.

Modules, from file to point (docs/architecture.md): ``bvh`` (text -> channels), ``kinematics``
(channels -> joint positions), ``skeleton`` (joint names -> roles), ``speed`` (positions -> v(n)),
``spectrum`` (v(n) -> PSD -> q_I, q_C), ``features`` (the pipeline of pure steps), ``clips`` (a file
-> its point), ``archive`` and ``evaluate`` (reference archives), ``cli`` (the command).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("mocap-stream")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
