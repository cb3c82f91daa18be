# End-to-end tests.
