"""The bench-script tests' checks: each prints ok or FAIL with what it checked; the test exits 1
if any failed (`sys.exit(exit_code())`)."""
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


def exit_code() -> int:
    return 1 if failures else 0
