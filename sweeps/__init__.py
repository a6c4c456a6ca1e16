"""The sweep platform: sweep specs, the Tune driver, MLflow tracking and reports."""

import os

# Ray's token auth on every cluster a sweep starts or joins. Set before ray is imported, as
# its clients read the mode then: a sweep's own local cluster makes and uses this user's
# token (~/.ray/auth_token), which a head from scripts/ray_head.sh also accepts. An explicit
# RAY_AUTH_MODE (a cluster of your own without auth) wins.
os.environ.setdefault("RAY_AUTH_MODE", "token")
