"""The database schema of a shared semantic map (PostgreSQL + PostGIS), version :data:`SCHEMA_VERSION`.

Everything lives in the PostgreSQL schema ``kgcop`` (``docs/postgis.md`` documents each column):

``kgcop.meta(key, value)``
    ``schema_version``, ``srid`` (always 0: map-frame metres, no geodetic reference), ``map_name``,
    ``pushed_at``, ``pushed_by`` (the kgcop version).
``kgcop.sa_class(iri, superclasses, displaceable)``
    the SA class hierarchy the map was pushed with: every class (full IRI) with all its SA superclasses
    (reflexive closure, as :class:`kgcop.runtime.compiled.Vocabulary` holds it) and its displaceable default.
``kgcop.sa(id, classes, annotations, displaceable, geom, owner, updated_at)``
    one row per semantic annotation: ``classes`` are class IRIs *with* their superclasses (so "SAs of class
    C, subclasses included" is ``classes && '{C}'``, served by a GIN index); ``annotations`` a JSON object
    (``direction``, ``label``, ...); ``geom`` the geometry in map-frame metres, SRID 0 (a CHECK: PostGIS
    does not enforce typmod SRID 0), GiST-indexed; ``owner`` NULL for the pushed map, else the robot or
    agent that writes the row (robots publish their own pose and detected humans as ``<owner>/<id>``).
``kgcop.behavior_area(id, ba, geom, lifetime, created_at, expires_at, origin)``
    behavior areas injected by a fleet manager (``kgcop map inject``): ``ba`` the paper's BA structure as
    given, ``geom`` its polygon, ``expires_at`` = ``created_at + lifetime`` (database clock) or NULL.

Change feed: statement-level triggers on ``kgcop.sa`` and ``kgcop.behavior_area`` send one
``NOTIFY kgcop_changes`` per statement, payload ``{"t": "sa"|"ba", "op": "INSERT"|..., "o": origin,
"ids": [...]}``; ``ids`` is null when they would not fit in a notification (8000 bytes) or for a
TRUNCATE: the listener reloads the table. ``o`` is the session's ``kgcop.origin`` setting, so a robot
skips the echo of its own writes. NOTIFY is transactional: listeners hear of a change when it commits.
"""
from __future__ import annotations

#: the version of the schema below; a database with another version is refused with a clear message
SCHEMA_VERSION = 1
#: the NOTIFY channel of the change feed
CHANNEL = "kgcop_changes"
#: the PostgreSQL schema that holds the tables
NAMESPACE = "kgcop"

DDL = f"""
create schema if not exists kgcop;

create table kgcop.meta (
    key   text primary key,
    value text not null
);

create table kgcop.sa_class (
    iri          text primary key check (iri <> ''),
    superclasses text[] not null check (iri = any(superclasses)),
    displaceable boolean
);

create table kgcop.sa (
    id           text primary key check (id <> '' and length(id) <= 200),
    classes      text[] not null check (cardinality(classes) > 0),
    annotations  jsonb not null default '{{}}'::jsonb check (jsonb_typeof(annotations) = 'object'),
    displaceable boolean not null,
    geom         geometry not null check (ST_SRID(geom) = 0) check (not ST_IsEmpty(geom)),
    owner        text,
    updated_at   timestamptz not null default clock_timestamp()
);
create index sa_geom_gist   on kgcop.sa using gist (geom);
create index sa_classes_gin on kgcop.sa using gin (classes);
create index sa_owner       on kgcop.sa (owner) where owner is not null;

create table kgcop.behavior_area (
    id         text primary key check (id <> '' and length(id) <= 200),
    ba         jsonb not null check (jsonb_typeof(ba) = 'object'),
    geom       geometry not null check (ST_SRID(geom) = 0 and GeometryType(geom) = 'POLYGON'),
    lifetime   double precision check (lifetime > 0),
    created_at timestamptz not null default clock_timestamp(),
    expires_at timestamptz,
    origin     text
);
create index behavior_area_expires on kgcop.behavior_area (expires_at);

create function kgcop.notify_change() returns trigger language plpgsql as $$
declare
    changed text[];
    payload text;
    origin  text := current_setting('kgcop.origin', true);
begin
    if TG_OP = 'INSERT' then
        select array_agg(id) into changed from new_rows;
    elsif TG_OP = 'DELETE' then
        select array_agg(id) into changed from old_rows;
    elsif TG_OP = 'UPDATE' then
        select array_agg(distinct id) into changed from (select id from new_rows union all select id from old_rows) u;
    end if;
    if TG_OP <> 'TRUNCATE' and changed is null then
        return null;
    end if;
    payload := json_build_object('t', TG_ARGV[0], 'op', TG_OP, 'o', origin, 'ids', changed)::text;
    if octet_length(payload) > 7900 then
        payload := json_build_object('t', TG_ARGV[0], 'op', TG_OP, 'o', origin, 'ids', null)::text;
    end if;
    perform pg_notify('{CHANNEL}', payload);
    return null;
end $$;

create trigger sa_insert after insert on kgcop.sa referencing new table as new_rows
    for each statement execute function kgcop.notify_change('sa');
create trigger sa_update after update on kgcop.sa referencing old table as old_rows new table as new_rows
    for each statement execute function kgcop.notify_change('sa');
create trigger sa_delete after delete on kgcop.sa referencing old table as old_rows
    for each statement execute function kgcop.notify_change('sa');
create trigger sa_truncate after truncate on kgcop.sa
    for each statement execute function kgcop.notify_change('sa');
create trigger ba_insert after insert on kgcop.behavior_area referencing new table as new_rows
    for each statement execute function kgcop.notify_change('ba');
create trigger ba_update after update on kgcop.behavior_area referencing old table as old_rows new table as new_rows
    for each statement execute function kgcop.notify_change('ba');
create trigger ba_delete after delete on kgcop.behavior_area referencing old table as old_rows
    for each statement execute function kgcop.notify_change('ba');
create trigger ba_truncate after truncate on kgcop.behavior_area
    for each statement execute function kgcop.notify_change('ba');

insert into kgcop.meta (key, value) values ('schema_version', '{SCHEMA_VERSION}'), ('srid', '0');
"""
