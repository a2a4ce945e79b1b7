"""System launcher, parameter files and the ispace command-line tool."""
