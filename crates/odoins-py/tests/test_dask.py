"""Many drives at once (issue 17, item 4): eight simulated drives aligned under a
dask.distributed LocalCluster of two worker processes give the same results as
the same drives aligned one after the other here."""

import pytest

distributed = pytest.importorskip("distributed")

SEEDS = range(1, 9)


def test_eight_drives_on_two_dask_workers_equal_the_serial_run():
    def one(seed):
        # Imported in the worker: the function travels by value.
        import odoins

        imu, odo, truth = odoins.simulate(seed=seed)
        report, history = odoins.align(imu, odo, sensors=truth.attrs["sensors"])
        return seed, report["estimates"], report["health"]["status"], history.iloc[-1].to_dict()

    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster, distributed.Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        got = client.gather(client.map(one, SEEDS, pure=False))
    serial = [one(s) for s in SEEDS]
    assert [g[0] for g in got] == list(SEEDS)
    # Bit for bit: the same code on the same inputs, whichever process runs it.
    assert got == serial
    # Eight different drives, not one result eight times.
    assert len({g[1]["odometer_scale_k"] for g in got}) == len(SEEDS)
