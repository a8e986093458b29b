# The plug-in package is installed by the tests, never imported from the test tree
# (--doctest-modules would otherwise import it from here).
collect_ignore = ["swatches_plugin"]
