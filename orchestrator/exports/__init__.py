"""Exports to third-party engines: the SSP file and Ecos."""
