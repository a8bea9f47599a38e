"""``python -m hand_retarget_ros.cli``: the ``hand-retarget`` command."""

from hand_retarget_ros.cli import main

raise SystemExit(main())
