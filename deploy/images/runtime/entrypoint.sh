#!/bin/sh
# Runs a semedge program. Where SEMEDGE_DB_PASSWORD_FILE names a file and SEMEDGE_DB_URL has
# a user but no password (postgresql://user@host:port/db), the password from the file is put
# into the URL, so the secret stays out of the container's configuration.
set -eu

urlencode() {
  case "$1" in
    *[!A-Za-z0-9._~-]*)
      printf '%s' "$1" | od -An -v -tx1 | tr -s ' \n' '\n\n' | sed '/^$/d' | while read -r h; do
        case "$h" in
          3[0-9]|4[1-9a-f]|5[0-9a]|6[1-9a-f]|7[0-9a]|2d|2e|5f|7e) printf "\\$(printf '%03o' "0x$h")" ;;
          *) printf '%%%s' "$h" ;;
        esac
      done
      ;;
    *) printf '%s' "$1" ;;
  esac
}

if [ -n "${SEMEDGE_DB_PASSWORD_FILE:-}" ] && [ -n "${SEMEDGE_DB_URL:-}" ]; then
  [ -r "$SEMEDGE_DB_PASSWORD_FILE" ] || { echo "semedge-entrypoint: cannot read $SEMEDGE_DB_PASSWORD_FILE" >&2; exit 1; }
  scheme="${SEMEDGE_DB_URL%%://*}"
  rest="${SEMEDGE_DB_URL#*://}"
  authority="${rest%%/*}"
  case "$authority" in
    *:*@*) ;;
    *@*)
      user="${authority%%@*}"
      password="$(cat "$SEMEDGE_DB_PASSWORD_FILE")"
      SEMEDGE_DB_URL="$scheme://$user:$(urlencode "$password")@${rest#*@}"
      export SEMEDGE_DB_URL
      unset password
      ;;
  esac
fi

exec "$@"
