"""Ports for this package's own servers lie below the ephemeral range, are free for UDP and TCP, are not handed
out twice by one process until its slice is used up, and come from disjoint slices in concurrent pytest-xdist
workers."""

import socket

import pytest

from dmp_recognition import local_ports


def test_ports_are_free_below_the_ephemeral_range_and_never_repeat():
    first_ephemeral = local_ports.ephemeral_range()[0]
    ports = [local_ports.free_port() for _ in range(50)]
    assert len(set(ports)) == 50
    assert all(local_ports.LOWEST_PORT <= p < first_ephemeral for p in ports)
    for p in ports[:5]:
        for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
            with socket.socket(socket.AF_INET, kind) as s:
                s.bind(("", p))


def test_a_port_some_socket_holds_is_not_handed_out():
    held = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    held.bind(("127.0.0.1", 0))
    try:
        assert not local_ports._bindable(held.getsockname()[1])
    finally:
        held.close()


def test_blocks_are_consecutive_and_do_not_overlap():
    a, b = local_ports.free_port_block(40), local_ports.free_port_block(40)
    assert abs(a - b) >= 40
    assert a + 40 <= local_ports.ephemeral_range()[0]


def test_a_block_still_fits_after_many_single_ports_and_the_slice_is_reused(monkeypatch):
    monkeypatch.setattr(local_ports, "_handed_out", set())
    width = len(local_ports._slice())
    singles = [local_ports.free_port() for _ in range(width // 2)]  # handed out in order: no fragments
    base = local_ports.free_port_block(40)
    assert not set(range(base, base + 40)) & set(singles)
    again = {local_ports.free_port() for _ in range(width)}  # more than is left: the slice is offered again
    assert len(again) > width // 2 and again <= set(local_ports._slice())


def test_workers_draw_from_disjoint_slices(monkeypatch):
    slices = []
    for worker in ("gw0", "gw1", "gw7"):
        monkeypatch.setenv("PYTEST_XDIST_WORKER", worker)
        slices.append(set(local_ports._slice()))
    assert all(slices) and not (slices[0] & slices[1]) and not (slices[1] & slices[2])


def test_an_exhausted_slice_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(local_ports, "_bindable", lambda port: False)
    with pytest.raises(RuntimeError, match="no 3 consecutive free ports in"):
        local_ports.free_port_block(3)
