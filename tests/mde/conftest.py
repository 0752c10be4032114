"""Fixtures of the MDE tests: the small bags committed under data/ (real transitions executed on
the emulated arm by `./mde collect --direct`) and MDE artifacts trained from them once per run."""
import pathlib

import pytest

DATA = pathlib.Path(__file__).resolve().parent / 'data'


@pytest.fixture(scope='session')
def small_bags():
    return DATA / 'box_small', DATA / 'box_small_test'


@pytest.fixture(scope='session')
def trained(tmp_path_factory, small_bags):
    """Artifacts trained by the real pipeline (`mdecli.train.train`) on the small bags, briefly."""
    from mde_estimators.network import TrainConfig

    from mdecli.train import train
    out = tmp_path_factory.mktemp('mde') / 'artifacts'
    rc = train([str(small_bags[0])], str(out), test_bags=[str(small_bags[1])], quiet=True,
               models=['analytical_pick_place', 'analytical_drawer', 'simulator'],
               config=TrainConfig(max_epochs=80, patience=20))
    assert rc == 0
    return out
