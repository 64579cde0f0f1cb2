#!/usr/bin/env bash
# Put ddev-control in place on a vehicle computer (or into a staging root):
#   cargo build --release --bins
#   sudo configs/systemd/install.sh [ROOT]          # ROOT defaults to /
# then, on the target: systemd-sysusers; systemd-tmpfiles --create; systemctl daemon-reload;
# systemctl enable --now ddev.target      (a HIL bench: systemctl start ddev-hil.target)
set -euo pipefail
cd "$(dirname "$0")/../.."
root="${1:-/}"
bin="${BIN:-target/release}"
for n in plant estimator ampc dyc allocator can-bridge; do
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
echo "installed into $root: /usr/bin/ddev-*, /etc/ddev/, units, sysusers.d, tmpfiles.d"
