#!/usr/bin/env bash
# mpirun for the tests: N ranks on this one machine, allowed as root (CI runs as root) and
# oversubscribed (more ranks than cores is a correctness check, not a timing).
# Usage: tests/dist/mpirun.sh N program args...
set -euo pipefail
n="$1"; shift
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1
# Waiting ranks yield the core (more ranks than cores, or a busy machine).
export OMPI_MCA_mpi_yield_when_idle=1
# One machine: start the ranks directly (no ssh/rsh agent needed, which a CI container may lack).
export OMPI_MCA_plm=isolated
# Shared memory and loopback TCP only: a CI container may have no other network.
export OMPI_MCA_btl=self,vader,tcp OMPI_MCA_btl_tcp_if_include=lo OMPI_MCA_oob_tcp_if_include=lo
exec mpirun -np "$n" "$@"
