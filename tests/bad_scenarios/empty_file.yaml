# a file with nothing but comments
# expect: {file}: <top level>: must be a mapping of scenario keys, got an empty file
