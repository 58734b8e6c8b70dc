"""The shipped scenario files of the long-scan suite (:mod:`scanvib.suite`)."""
