# a binary file, not UTF-8 text
# expect: {file}: not a text file (line 3 is not UTF-8); a scenario is YAML text
name: ÿþ bad
