"""The pass/fail tally of the Python test scripts: one line per check, and the closing
`N passed, N failed` line ctest's PASS_REGULAR_EXPRESSION reads."""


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
