"""Peer process: the real recorder (clutch_rig.nodes.record, as installed) whose rcl take fails.

    rec_failing_take.py AFTER RECORD_ARGS...

Runs ``record RECORD_ARGS...`` in this process with one fault injected below the recorder:
``rcl_take_serialized_message`` (the ctypes function :class:`DirectTake` binds) answers
``RCL_RET_ERROR`` (1, rcl/types.h) instead of taking, from the ``AFTER + 1``-th call that would
have taken a message on -- the rcl error other than 401 "take failed" a real subscription can
give. Every message before it was really taken. At exit it prints one JSON line to stdout:
``{"taken": N}``, the messages rcl handed over (what the bag must hold), and exits with the
recorder's code.
"""

from __future__ import annotations

import json
import sys
from typing import Any

from clutch_rig.nodes import record

#: rcl/types.h RCL_RET_ERROR
RCL_RET_ERROR = 1


def main() -> int:
    after = int(sys.argv[1])
    taken = 0
    real_init = record.DirectTake.__init__

    def init(self: record.DirectTake) -> None:
        real_init(self)
        real_take = self.take

        def take(*args: Any) -> int:
            nonlocal taken
            if taken >= after:
                return RCL_RET_ERROR
            rc = int(real_take(*args))
            if rc == 0:
                taken += 1
            return rc

        self.take = take  # type: ignore[assignment]

    record.DirectTake.__init__ = init  # type: ignore[method-assign]
    sys.argv = ["record", *sys.argv[2:]]
    code = record.main()
    print(json.dumps({"taken": taken}), flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
