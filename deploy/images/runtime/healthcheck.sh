#!/bin/bash
# Health checks of the semedge containers, for programs that serve no gRPC health service
# (semedge-ingest has one: `semedge-upload --health`). Bash for /dev/tcp; the image has no
# curl or netcat.
#
#   semedge-healthcheck http HOST:PORT PATH         an HTTP GET answers 200 (semedge-tiles /health)
#   semedge-healthcheck worker PROGRAM HOST:PORT    PROGRAM runs and the database port accepts
#                                                   connections (semedge-merge, semedge-reconstruct)
#
# Exit 0: healthy, 1: not.
set -u

say() { echo "semedge-healthcheck: $*" >&2; }

# tcp_open HOST:PORT FD: opens a connection on file descriptor FD, within 3 s.
tcp_open() {
  local host="${1%:*}" port="${1##*:}" fd="$2"
  eval "exec $fd<>/dev/tcp/$host/$port" 2>/dev/null
}

case "${1:-}" in
  http)
    [ $# -eq 3 ] || { say "usage: http HOST:PORT PATH"; exit 1; }
    host="${2%:*}"
    tcp_open "$2" 3 || { say "cannot connect to $2"; exit 1; }
    printf 'GET %s HTTP/1.0\r\nHost: %s\r\nConnection: close\r\n\r\n' "$3" "$host" >&3
    IFS=' ' read -r -t 3 _ status _ <&3 || { say "no answer from $2"; exit 1; }
    exec 3<&-
    [ "$status" = 200 ] || { say "GET $3: status ${status:-none}"; exit 1; }
    ;;
  worker)
    [ $# -eq 3 ] || { say "usage: worker PROGRAM HOST:PORT"; exit 1; }
    found=0
    for cmdline in /proc/[0-9]*/cmdline; do
      IFS= read -r -d '' argv0 <"$cmdline" 2>/dev/null || continue
      [ "${argv0##*/}" = "$2" ] && { found=1; break; }
    done
    [ "$found" = 1 ] || { say "$2 is not running"; exit 1; }
    tcp_open "$3" 3 || { say "database $3 unreachable"; exit 1; }
    exec 3<&-
    ;;
  *)
    say "usage: http HOST:PORT PATH | worker PROGRAM HOST:PORT"
    exit 1
    ;;
esac
exit 0
