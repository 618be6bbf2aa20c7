# Sourced by the project's scripts: Debian packages a fresh machine may lack.
# `apt_install PKG...` installs with apt-get (via sudo when not root);
# a C linker (`cc`, build-essential) is what rustc needs to link anything.

apt_install() {
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "aifnav: please install $* (no apt-get on this machine)" >&2
    return 1
  fi
  local sudo_cmd=""
  [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  # Non-interactive: a package that asks (e.g. tzdata) must not stall CI.
  $sudo_cmd env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $sudo_cmd env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@"
}

command -v cc >/dev/null 2>&1 || apt_install build-essential
