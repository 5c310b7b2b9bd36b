#!/usr/bin/env bash
# Install (Debian package) and start a PostgreSQL server on loopback with a user and
# database for the tests. Idempotent: safe to run when the server already runs.
set -euo pipefail
if ! command -v pg_ctlcluster >/dev/null 2>&1; then
  apt-get update
  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends postgresql
fi
version=$(ls /etc/postgresql | sort -V | tail -n 1)
pg_ctlcluster "$version" main start 2>/dev/null || true
for _ in $(seq 1 30); do
  pg_isready -h 127.0.0.1 -p 5432 >/dev/null 2>&1 && break
  sleep 1
done
su postgres -c "psql -tAc \"SELECT 1 FROM pg_roles WHERE rolname='sb3mapf'\"" | grep -q 1 \
  || su postgres -c "psql -c \"CREATE USER sb3mapf WITH PASSWORD 'sb3mapf'\""
su postgres -c "psql -tAc \"SELECT 1 FROM pg_database WHERE datname='sb3mapf'\"" | grep -q 1 \
  || su postgres -c "createdb -O sb3mapf sb3mapf"
