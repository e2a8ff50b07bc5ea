"""Everything fbl writes or draws: atomic files, run folders, plots per subject, the HTML and Markdown report, animations."""
