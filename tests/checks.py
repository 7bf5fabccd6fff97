"""The pass/fail tally of the Python test scripts: one line per check, and the closing
`N passed, N failed` line ctest's PASS_REGULAR_EXPRESSION reads."""

import os
import shutil


class Checks:
    def __init__(self):
        self.passed, self.failed = 0, 0

    def __call__(self, ok, what):
        """Records and prints one check; returns whether it passed."""
        print(("ok    " if ok else "FAIL  ") + what, flush=True)
        if ok:
            self.passed += 1
        else:
            self.failed += 1
        return ok


def run_case(cases, cli, work, case):
    """Runs cases[case](cli, its own empty folder under work, checks) and prints the closing
    line; the exit status (1 when a check failed)."""
    work = os.path.join(os.path.abspath(work), case)
    if os.path.isdir(work):
        for root, dirs, _ in os.walk(work):  # a read-only folder of an earlier run
            for d in dirs:
                os.chmod(os.path.join(root, d), 0o755)
        shutil.rmtree(work)
    os.makedirs(work)
    check = Checks()
    cases[case](cli, work, check)
    print(f"{check.passed} passed, {check.failed} failed")
    return 1 if check.failed else 0
