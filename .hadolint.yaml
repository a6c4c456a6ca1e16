# Pinning every Debian package to a version breaks the build whenever Debian updates the
# point release; the base image tag pins the distribution instead.
ignored:
  - DL3008
failure-threshold: info
