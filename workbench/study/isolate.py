"""Run one pickled job read from stdin in this process; write its pickled result dict to stdout.

Used by the Dask executor to enforce the per-design timeout: the task runs this module in a
child process that `subprocess.run(timeout=...)` can kill. Anything the stage prints goes to
stderr so that stdout carries only the result.
"""

import os
import pickle
import sys

from workbench.study.executors import execute_job


def main() -> None:
    job = pickle.loads(sys.stdin.buffer.read())
    result_fd = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    result = execute_job(job).to_dict()
    with os.fdopen(result_fd, "wb") as out:
        out.write(pickle.dumps(result))


if __name__ == "__main__":
    main()
