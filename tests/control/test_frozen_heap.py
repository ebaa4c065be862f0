import gc

import pytest

from rotipbot.control.episode import frozen_heap


def test_the_heap_before_the_loop_is_frozen_while_it_runs_and_released_after_even_on_error():
    before = [object() for _ in range(1000)]
    assert gc.get_freeze_count() == 0
    with frozen_heap():
        assert gc.get_freeze_count() >= len(before)  # what existed before is out of the collector's reach
    assert gc.get_freeze_count() == 0
    with pytest.raises(RuntimeError), frozen_heap():
        raise RuntimeError("an abort inside the loop")
    assert gc.get_freeze_count() == 0
