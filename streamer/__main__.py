"""``python -m mocap_stream``: the same as the ``mocap-stream`` command."""

from .cli import main

raise SystemExit(main())
