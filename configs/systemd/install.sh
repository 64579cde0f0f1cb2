#!/usr/bin/env bash
# Put ddev-control in place on a vehicle computer (or into a staging root):
#   cargo build --release --bins
#   sudo configs/systemd/install.sh [ROOT]          # ROOT defaults to /
# then, on the target: systemd-sysusers; systemd-tmpfiles --create; systemctl daemon-reload;
# systemctl enable --now ddev.target      (a HIL bench: systemctl start ddev-hil.target)
#
#   configs/systemd/install.sh --staging ROOT
# installs the same files into ROOT and rewrites them to run from there, without systemd and
# without a CAN interface (what the deployment test runs): every absolute path of the stack
# (/usr/bin, /etc/ddev, /var/lib/ddev, /run/ddev) becomes ROOT/…, the CAN backend becomes the
# virtual bus, and the folders sysusers.d/tmpfiles.d would make are made (owned by the ddev
# user when it exists). Nothing else changes: the units' ExecStart= lines, the run spec's
# values, the binaries.
# BIN (default target/release) is where the binaries are taken from.
set -euo pipefail
cd "$(dirname "$0")/../.."
staging=0
if [ "${1:-}" = "--staging" ]; then
    staging=1
    shift
    [ -n "${1:-}" ] || { echo "usage: $0 --staging ROOT" >&2; exit 2; }
fi
root="${1:-/}"
bin="${BIN:-target/release}"
for n in plant estimator gnss ampc dyc allocator can-bridge; do
    [ -x "$bin/ddev-$n" ] || { echo "$bin/ddev-$n: not built (cargo build --release --bins)" >&2; exit 1; }
    install -D -m 0755 "$bin/ddev-$n" "$root/usr/bin/ddev-$n"
done
install -D -m 0755 "$bin/ddev" "$root/usr/bin/ddev"
for d in vehicle scenarios controllers can deploy; do
    install -d "$root/etc/ddev/$d"
    install -m 0644 configs/$d/* "$root/etc/ddev/$d/"
done
install -D -m 0644 configs/systemd/run.toml "$root/etc/ddev/run.toml"
for u in configs/systemd/*.service configs/systemd/*.target; do
    install -D -m 0644 "$u" "$root/usr/lib/systemd/system/$(basename "$u")"
done
install -D -m 0644 configs/systemd/ddev.sysusers.conf "$root/usr/lib/sysusers.d/ddev.conf"
install -D -m 0644 configs/systemd/ddev.tmpfiles.conf "$root/usr/lib/tmpfiles.d/ddev.conf"
if [ "$staging" = 1 ]; then
    abs=$(cd "$root" && pwd)
    for f in "$abs/etc/ddev/run.toml" "$abs"/usr/lib/systemd/system/*; do
        sed -i -e "s|/usr/bin/|$abs/usr/bin/|g" -e "s|/etc/ddev|$abs/etc/ddev|g" \
            -e "s|/var/lib/ddev|$abs/var/lib/ddev|g" -e "s|/run/ddev|$abs/run/ddev|g" "$f"
    done
    sed -i 's|^backend = "socketcan"|backend = "virtual"|' "$abs/etc/ddev/run.toml"
    # what systemd-tmpfiles would create from ddev.tmpfiles.conf
    install -d -m 0750 "$abs/var/lib/ddev" "$abs/run/ddev" "$abs/run/ddev/iceoryx2"
    chmod 0755 "$abs"
    if id ddev >/dev/null 2>&1; then
        chown ddev:ddev "$abs/var/lib/ddev" "$abs/run/ddev" "$abs/run/ddev/iceoryx2"
    fi
    echo "staged into $abs: paths under it, CAN on the virtual bus; run each unit's ExecStart= line"
else
    echo "installed into $root: /usr/bin/ddev-*, /etc/ddev/, units, sysusers.d, tmpfiles.d"
fi
