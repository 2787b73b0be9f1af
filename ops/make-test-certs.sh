#!/usr/bin/env bash
# Makes a test certificate authority and certificates for secv's mTLS configurations
# (ops/zenoh/daemon-mtls.json5, ops/zenoh/peer-mtls.json5) in DIR (default ./certs):
#   ca.pem, ca-key.pem            the authority (keep ca-key.pem off the machines)
#   daemon.pem, daemon-key.pem    the daemon's, for 127.0.0.1, localhost and any SAN given
#   <name>.pem, <name>-key.pem    one per peer NAME, common name NAME (the ACL's subject);
#                                 NAME=SAN[,SAN]... adds the addresses it is reached at
# For a test bench or a lab LAN; a deployment's authority is its own.
#   usage: ops/make-test-certs.sh [-d DIR] [-s SAN]... NAME[=SAN,...]...
#   e.g.   ops/make-test-certs.sh -d certs -s IP:192.0.2.10 driver tvc observer operator
#          ops/make-test-certs.sh -d certs router-h1=IP:10.77.0.1,IP:127.0.0.1 daemon-h1
set -euo pipefail
dir=certs
sans="IP:127.0.0.1,DNS:localhost"
while getopts "d:s:" o; do
  case "$o" in
    d) dir=$OPTARG ;;
    s) sans="$sans,$OPTARG" ;;
    *) echo "usage: $0 [-d DIR] [-s SAN]... NAME..." >&2; exit 2 ;;
  esac
done
shift $((OPTIND - 1))
command -v openssl >/dev/null || { echo "$0: openssl is not installed" >&2; exit 1; }
mkdir -p "$dir"
cd "$dir"
days=825
if [ ! -f ca.pem ]; then
  openssl req -x509 -newkey rsa:2048 -nodes -keyout ca-key.pem -out ca.pem -days "$days" \
    -subj "/CN=secv test CA" -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
fi
# sign NAME SAN USAGE: a key and a certificate for NAME signed by the authority.
sign() {
  local name=$1 san=$2 usage=$3
  openssl req -newkey rsa:2048 -nodes -keyout "$name-key.pem" -out "$name.csr" \
    -subj "/CN=$name" 2>/dev/null
  printf 'subjectAltName=%s\nextendedKeyUsage=%s\nbasicConstraints=CA:FALSE\n' "$san" "$usage" >"$name.ext"
  openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial \
    -out "$name.pem" -days "$days" -extfile "$name.ext" 2>/dev/null
  rm -f "$name.csr" "$name.ext"
  chmod 600 "$name-key.pem"
}
sign daemon "$sans" serverAuth,clientAuth
names=()
for arg in "$@"; do
  name=${arg%%=*}
  case "$name" in
    "" | *[!A-Za-z0-9._-]*)
      echo "$0: '$name': a name is letters, digits, '.', '_' and '-'" >&2
      exit 2
      ;;
  esac
  san="DNS:$name"
  [ "$arg" = "$name" ] || san="$san,${arg#*=}"
  sign "$name" "$san" clientAuth,serverAuth
  names+=("$name")
done
echo "certificates in $(pwd): ca.pem daemon.pem $(printf '%s.pem ' "${names[@]}")"
