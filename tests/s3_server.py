"""A real S3-protocol server on loopback for the tests of stores on object storage (issue 28).

moto's server mode (:class:`moto.server.ThreadedMotoServer`) runs in a thread of the test
process on ``127.0.0.1`` and a port the system picks; the tests reach it through s3fs, the way a
sweep on a real bucket does.  Nothing here talks to anything but ``127.0.0.1``.

* :func:`s3_server` (session) starts the server and points every S3 client of this process --
  and of every process started from it afterwards: Dask worker processes and their nannies, CLI
  subprocesses -- at it through the usual environment variables (fake credentials,
  ``AWS_DEFAULT_REGION``, ``AWS_ENDPOINT_URL``; botocore reads the endpoint from there, so
  stores need no ``storage_options``).  A process inherits its environment when it starts:
  a fixture that starts worker processes for S3 must depend on this one.  At the end the
  server is stopped and every variable it set is restored.
* :func:`s3_store_url` (function) creates a fresh, empty bucket and yields
  ``"s3://<bucket>/store"``; the bucket is emptied and removed afterwards.

:func:`new_bucket`, :func:`enable_versioning`, :func:`object_versions`, :func:`get_objects`
and :func:`remove_bucket` serve the tests' own checks.  Other test files use the fixtures after
``from s3_server import s3_server, s3_store_url`` (or through ``tests/conftest.py``).  moto
(with boto3) is in the test extra and s3fs in the s3 extra, both installed by ``make test``:
nothing here skips.
"""
import os
import secrets
from contextlib import contextmanager

import pytest

#: the fake credentials and region of the loopback server (moto accepts any)
FAKE_ENVIRONMENT = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
                    "AWS_SECURITY_TOKEN": "testing", "AWS_SESSION_TOKEN": "testing",
                    "AWS_DEFAULT_REGION": "us-east-1"}
#: variables that would point a client elsewhere (a profile, a config or credentials file, an
#: endpoint for S3 only, which beats AWS_ENDPOINT_URL): removed while the server runs
FOREIGN = ("AWS_PROFILE", "AWS_DEFAULT_PROFILE", "AWS_ROLE_ARN", "AWS_WEB_IDENTITY_TOKEN_FILE",
           "AWS_CONTAINER_CREDENTIALS_RELATIVE_URI", "AWS_CONTAINER_CREDENTIALS_FULL_URI",
           "AWS_IGNORE_CONFIGURED_ENDPOINT_URLS")


def clear_s3fs_cache():
    """Forget cached S3 file systems (fsspec keeps instances, each with a client made from the
    environment of its time): the next one reads the environment as it is now."""
    import s3fs

    s3fs.S3FileSystem.clear_instance_cache()


@contextmanager
def s3_environment(endpoint, config_dir):
    """Point S3 clients at ``endpoint`` (``http://127.0.0.1:PORT``) through ``os.environ`` for
    the duration; on exit each variable this changed is as it was before (whatever else
    changed meanwhile, e.g. a test's monkeypatch, is left to its owner)."""
    wanted = dict(FAKE_ENVIRONMENT, AWS_ENDPOINT_URL=endpoint, AWS_ENDPOINT_URL_S3=endpoint,
                  # no ~/.aws of whoever runs the tests, no metadata service, no proxy for loopback
                  AWS_CONFIG_FILE=os.path.join(config_dir, "config"),
                  AWS_SHARED_CREDENTIALS_FILE=os.path.join(config_dir, "credentials"),
                  AWS_EC2_METADATA_DISABLED="true")
    no_proxy = ",".join(filter(None, [os.environ.get("NO_PROXY", ""), "127.0.0.1", "localhost"]))
    wanted.update(NO_PROXY=no_proxy, no_proxy=no_proxy)
    saved = {name: os.environ.get(name) for name in (*wanted, *FOREIGN)}
    try:
        for name in FOREIGN:
            os.environ.pop(name, None)
        os.environ.update(wanted)
        clear_s3fs_cache()
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        clear_s3fs_cache()


@pytest.fixture(scope="session")
def s3_server(tmp_path_factory):
    """The loopback S3 server: ``http://127.0.0.1:PORT`` (module docstring).  Started on first
    use, stopped at the end of the session; ``os.environ`` points S3 clients at it meanwhile."""
    import logging

    from moto.server import ThreadedMotoServer

    requests_log = logging.getLogger("werkzeug")  # one INFO record per request, else in every report
    level = requests_log.level
    requests_log.setLevel(logging.WARNING)
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    try:
        host, port = server.get_host_and_port()
        assert host == "127.0.0.1" and port > 0, (host, port)
        endpoint = f"http://127.0.0.1:{port}"
        with s3_environment(endpoint, os.fspath(tmp_path_factory.mktemp("aws-config"))):
            yield endpoint
    finally:
        server.stop()
        requests_log.setLevel(level)


def s3_filesystem():
    """A fresh S3FileSystem on the loopback server (listings not cached)."""
    import s3fs

    return s3fs.S3FileSystem(skip_instance_cache=True, use_listings_cache=False)


def s3_client():
    """A boto3 S3 client on the loopback server (for reading objects in bulk in the tests' own
    checks: s3fs asks for each object's head before its body)."""
    import boto3

    return boto3.session.Session().client("s3")


def get_objects(names):
    """The bytes of the objects ``names`` (``bucket/key`` each), fetched 8 at a time."""
    from concurrent.futures import ThreadPoolExecutor

    client = s3_client()

    def get(name):
        bucket, key = name.split("/", 1)
        return client.get_object(Bucket=bucket, Key=key)["Body"].read()

    with ThreadPoolExecutor(8) as pool:
        return list(pool.map(get, names))


def new_bucket(prefix="hybridocc-test"):
    """Create an empty bucket with a fresh name on the server; returns its name."""
    name = f"{prefix}-{secrets.token_hex(6)}"
    s3_filesystem().mkdir(name)
    return name


def enable_versioning(bucket):
    """Keep every version of every object of ``bucket``: then :func:`object_versions` counts
    how often each key was written (an overwrite is a second version)."""
    s3_filesystem().call_s3("put_bucket_versioning", Bucket=bucket, VersioningConfiguration={"Status": "Enabled"})


def object_versions(bucket, prefix=""):
    """``{key: number of versions}`` of the objects of a versioned ``bucket`` under ``prefix``
    (delete markers not counted)."""
    fs, counts, marker = s3_filesystem(), {}, {}
    while True:
        page = fs.call_s3("list_object_versions", Bucket=bucket, Prefix=prefix, **marker)
        for version in page.get("Versions", []):
            counts[version["Key"]] = counts.get(version["Key"], 0) + 1
        if not page.get("IsTruncated"):
            return counts
        marker = {"KeyMarker": page["NextKeyMarker"], "VersionIdMarker": page["NextVersionIdMarker"]}


def remove_bucket(bucket):
    """Delete every object (and version) of ``bucket`` and the bucket; best effort."""
    fs = s3_filesystem()
    try:
        page = fs.call_s3("list_object_versions", Bucket=bucket)
        while True:
            doomed = [{"Key": v["Key"], "VersionId": v["VersionId"]}
                      for v in page.get("Versions", []) + page.get("DeleteMarkers", [])]
            for start in range(0, len(doomed), 1000):
                fs.call_s3("delete_objects", Bucket=bucket, Delete={"Objects": doomed[start:start + 1000]})
            if not page.get("IsTruncated"):
                break
            page = fs.call_s3("list_object_versions", Bucket=bucket, KeyMarker=page["NextKeyMarker"],
                              VersionIdMarker=page["NextVersionIdMarker"])
        fs.call_s3("delete_bucket", Bucket=bucket)
    except Exception:  # noqa: BLE001 - a bucket left on a server about to stop harms nothing
        pass


@pytest.fixture
def s3_store_url(s3_server):
    """``"s3://<a fresh bucket>/store"``: where a test's store goes (not created yet)."""
    bucket = new_bucket()
    try:
        yield f"s3://{bucket}/store"
    finally:
        remove_bucket(bucket)
