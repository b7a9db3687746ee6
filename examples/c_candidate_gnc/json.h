/* A small JSON reader (RFC 8259 values into a tree), enough for the atlas vehicle data file
 * and ATLAS_EXPECT_SUBSCRIBERS. No writer, no streaming; the whole text is parsed at once. */
#ifndef C_CANDIDATE_GNC_JSON_H
#define C_CANDIDATE_GNC_JSON_H

#include <stddef.h>

typedef enum { JSON_NULL, JSON_BOOL, JSON_NUMBER, JSON_STRING, JSON_ARRAY, JSON_OBJECT } json_type;

typedef struct json_value {
  json_type type;
  double number;              /* JSON_NUMBER; JSON_BOOL: 0 or 1 */
  char *string;               /* JSON_STRING (UTF-8, NUL-terminated) */
  size_t n;                   /* JSON_ARRAY / JSON_OBJECT: number of items */
  struct json_value **items;  /* the items, in order */
  char **keys;                /* JSON_OBJECT: the key of each item */
} json_value;

/* Parse text; NULL on error with a message in err (line and column). Free with json_free. */
json_value *json_parse(const char *text, char *err, size_t err_len);
/* Read a whole file and parse it; NULL on error (message in err). */
json_value *json_parse_file(const char *path, char *err, size_t err_len);
void json_free(json_value *v);

/* Lookups: NULL when absent or of another type. json_path takes "a.b.c" (object keys only). */
const json_value *json_get(const json_value *obj, const char *key);
const json_value *json_at(const json_value *arr, size_t i);
const json_value *json_path(const json_value *root, const char *dotted);

#endif
