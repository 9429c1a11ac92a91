"""The executors: a failed job stops none of the others."""

import pytest

from skilllib.parallel import Executor, Job, run_jobs


def _square_or_fail(x: int) -> int:
    if x in (2, 4):
        raise ValueError(f"job of {x} failed on purpose")
    return x * x


@pytest.mark.parametrize("kind", ["serial", "process"])
def test_a_failed_job_stops_none_of_the_others(kind):
    done = {}
    jobs = [Job(_square_or_fail, {"x": x}) for x in range(6)]
    with pytest.raises(ValueError, match="job of 2 failed on purpose") as caught:
        run_jobs(jobs, Executor(kind, 2), on_done=lambda i, r: done.__setitem__(i, r))
    # every other job ran and was seen as it finished; the first failure raised, with a note
    assert done == {0: 0, 1: 1, 3: 9, 5: 25}
    assert caught.value.__notes__ == ["2 of 6 jobs failed (job 2, 4); the others ran to their "
                                      "end"]
    assert run_jobs(jobs[:2], Executor(kind, 2)) == [0, 1]  # none failed: the results
