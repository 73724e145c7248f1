"""Every test run uses its own persistent compiled-function cache, never the user's."""
import os
import tempfile

# Set at import, before any test (or CLI subprocess a test starts) reads it.
os.environ["GEARHBM_CACHE_DIR"] = tempfile.mkdtemp(prefix="gearhbm-test-cache-")
import atexit  # noqa: E402
import shutil  # noqa: E402

atexit.register(shutil.rmtree, os.environ["GEARHBM_CACHE_DIR"], True)
