# Sourced by .ci/run (bash): a throwaway PostgreSQL cluster on loopback for the test suite.
# Installs Debian's postgresql when missing, initdb's a cluster in a temp dir as the postgres
# user, starts it on 127.0.0.1 only, creates the role and database, exports
# ATG_TEST_POSTGRES_URL, and stops the cluster when the calling shell exits.
# Run by hand: `source .ci/postgres.sh` (as root); `atg_postgres_stop` stops it.

atg_postgres_start() {
    if ! compgen -G "/usr/lib/postgresql/*/bin/pg_ctl" >/dev/null; then
        apt-get update -q
        apt-get install -y -q --no-install-recommends postgresql
    fi
    local bin
    bin=$(compgen -G "/usr/lib/postgresql/*/bin" | sort -V | tail -1)
    ATG_PG_DIR=$(mktemp -d /tmp/atg-pg.XXXXXX)
    chown postgres: "$ATG_PG_DIR"
    ATG_PG_PORT=${ATG_PG_PORT:-$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')}
    runuser -u postgres -- "$bin/initdb" -D "$ATG_PG_DIR/data" -U postgres -A trust \
        --no-sync >"$ATG_PG_DIR/initdb.log"
    runuser -u postgres -- "$bin/pg_ctl" -D "$ATG_PG_DIR/data" -l "$ATG_PG_DIR/server.log" -w \
        -o "-c listen_addresses=127.0.0.1 -p $ATG_PG_PORT -k $ATG_PG_DIR -c fsync=off -c max_connections=200" \
        start >/dev/null
    ATG_PG_BIN=$bin
    local psql=("$bin/psql" -q -h 127.0.0.1 -p "$ATG_PG_PORT" -U postgres -v ON_ERROR_STOP=1)
    "${psql[@]}" -c "CREATE ROLE atg LOGIN PASSWORD 'atg' CREATEDB"
    "${psql[@]}" -c "CREATE DATABASE atg_test OWNER atg"
    export ATG_TEST_POSTGRES_URL="postgresql+psycopg://atg:atg@127.0.0.1:$ATG_PG_PORT/atg_test"
    echo "PostgreSQL $("$bin/postgres" --version | awk '{print $3}') on 127.0.0.1:$ATG_PG_PORT"
}

atg_postgres_stop() {
    if [ -n "${ATG_PG_DIR:-}" ] && [ -d "$ATG_PG_DIR/data" ]; then
        runuser -u postgres -- "$ATG_PG_BIN/pg_ctl" -D "$ATG_PG_DIR/data" -m fast -w stop \
            >/dev/null 2>&1 || true
        rm -rf "$ATG_PG_DIR"
    fi
}
