#!/usr/bin/env bash
# Makes the credentials of a swarm across hosts with TLS and mutual
# authentication: a certificate authority (ca.pem, and ca.key, which signs and
# then belongs offline) and, for each host named, <host>.pem and <host>.key
# signed by it. Give every host ca.pem and its own pair (`bridge --tls-dir`,
# or `coordinator run --hosts` with GROUNDING_SWARM_TLS_DIR); a peer without a
# certificate from this CA cannot open a session with any of them.
#
#   scripts/tls-credentials.sh DIR HOST...      e.g. scripts/tls-credentials.sh creds a b c
#
# Keys are EC P-256, certificates valid for 30 days; the directory and the keys
# are readable by their owner only.
set -euo pipefail
[ $# -ge 2 ] || { sed -n '2,/^set -/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//' >&2; exit 2; }
command -v openssl >/dev/null || { echo "tls-credentials: needs openssl" >&2; exit 2; }
dir="$1"; shift
for h in "$@"; do
  case "$h" in
    ''|*[!A-Za-z0-9_-]*) echo "tls-credentials: host name $h: use A-Z a-z 0-9 _ -" >&2; exit 2 ;;
  esac
done
umask 077
mkdir -p "$dir"
days=30
if [ ! -f "$dir/ca.pem" ]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days "$days" \
    -subj "/CN=grounding-swarm CA" -keyout "$dir/ca.key" -out "$dir/ca.pem" 2>/dev/null
fi
for h in "$@"; do
  # zenoh's TLS wants a subject alternative name; hosts are reached by IP
  # address and names are not checked (verify_name_on_connect off), so the
  # host's name is the DNS name the certificate carries.
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=$h" \
    -keyout "$dir/$h.key" -out "$dir/$h.csr" 2>/dev/null
  printf 'subjectAltName=DNS:%s\nextendedKeyUsage=serverAuth,clientAuth\n' "$h" > "$dir/$h.ext"
  openssl x509 -req -in "$dir/$h.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" \
    -CAcreateserial -days "$days" -extfile "$dir/$h.ext" -out "$dir/$h.pem" 2>/dev/null
  rm -f "$dir/$h.csr" "$dir/$h.ext"
  echo "$dir/$h.pem, $dir/$h.key"
done
rm -f "$dir/ca.srl"
echo "$dir/ca.pem (give it to every host; keep $dir/ca.key offline)"
