/* A small recursive-descent JSON reader; see json.h. */
#include "json.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
  const char *s;
  size_t i;
  char *err;
  size_t err_len;
  int failed;
} parser;

static void fail(parser *p, const char *what)
{
  if (p->failed) {
    return;
  }
  p->failed = 1;
  size_t line = 1, col = 1;
  for (size_t k = 0; k < p->i && p->s[k]; ++k) {
    if (p->s[k] == '\n') {
      ++line;
      col = 1;
    } else {
      ++col;
    }
  }
  snprintf(p->err, p->err_len, "%s at line %zu, column %zu", what, line, col);
}

static void skip_ws(parser *p)
{
  while (p->s[p->i] == ' ' || p->s[p->i] == '\t' || p->s[p->i] == '\n' || p->s[p->i] == '\r') {
    ++p->i;
  }
}

static json_value *new_value(json_type t)
{
  json_value *v = calloc(1, sizeof(*v));
  if (v) {
    v->type = t;
  }
  return v;
}

static json_value *parse_value(parser *p, int depth);

static int push(json_value *v, json_value *item, char *key)
{
  json_value **items = realloc(v->items, (v->n + 1) * sizeof(*items));
  if (!items) {
    return 0;
  }
  v->items = items;
  if (v->type == JSON_OBJECT) {
    char **keys = realloc(v->keys, (v->n + 1) * sizeof(*keys));
    if (!keys) {
      return 0;
    }
    v->keys = keys;
    v->keys[v->n] = key;
  }
  v->items[v->n++] = item;
  return 1;
}

static void put_utf8(char *out, size_t *k, unsigned cp)
{
  if (cp < 0x80) {
    out[(*k)++] = (char)cp;
  } else if (cp < 0x800) {
    out[(*k)++] = (char)(0xC0 | (cp >> 6));
    out[(*k)++] = (char)(0x80 | (cp & 0x3F));
  } else {
    out[(*k)++] = (char)(0xE0 | (cp >> 12));
    out[(*k)++] = (char)(0x80 | ((cp >> 6) & 0x3F));
    out[(*k)++] = (char)(0x80 | (cp & 0x3F));
  }
}

static char *parse_string(parser *p)
{
  if (p->s[p->i] != '"') {
    fail(p, "expected a string");
    return NULL;
  }
  ++p->i;
  size_t start = p->i, len = 0;
  while (p->s[start + len] && p->s[start + len] != '"') {
    len += (p->s[start + len] == '\\' && p->s[start + len + 1]) ? 2 : 1;
  }
  char *out = malloc(len + 1);
  if (!out) {
    fail(p, "out of memory");
    return NULL;
  }
  size_t k = 0;
  while (p->s[p->i] != '"') {
    char c = p->s[p->i];
    if (!c) {
      free(out);
      fail(p, "unterminated string");
      return NULL;
    }
    ++p->i;
    if (c != '\\') {
      out[k++] = c;
      continue;
    }
    char e = p->s[p->i++];
    switch (e) {
      case '"': out[k++] = '"'; break;
      case '\\': out[k++] = '\\'; break;
      case '/': out[k++] = '/'; break;
      case 'b': out[k++] = '\b'; break;
      case 'f': out[k++] = '\f'; break;
      case 'n': out[k++] = '\n'; break;
      case 'r': out[k++] = '\r'; break;
      case 't': out[k++] = '\t'; break;
      case 'u': {
        unsigned cp = 0;
        for (int d = 0; d < 4; ++d) {
          char h = p->s[p->i++];
          cp <<= 4;
          if (h >= '0' && h <= '9') {
            cp |= (unsigned)(h - '0');
          } else if (h >= 'a' && h <= 'f') {
            cp |= (unsigned)(h - 'a' + 10);
          } else if (h >= 'A' && h <= 'F') {
            cp |= (unsigned)(h - 'A' + 10);
          } else {
            free(out);
            fail(p, "bad \\u escape");
            return NULL;
          }
        }
        put_utf8(out, &k, cp);   /* \uXXXX is at most 3 bytes: fits the 6 characters it replaces */
        break;
      }
      default:
        free(out);
        fail(p, "bad escape");
        return NULL;
    }
  }
  ++p->i;
  out[k] = '\0';
  return out;
}

static json_value *parse_container(parser *p, int depth, int object)
{
  json_value *v = new_value(object ? JSON_OBJECT : JSON_ARRAY);
  if (!v) {
    fail(p, "out of memory");
    return NULL;
  }
  ++p->i;
  skip_ws(p);
  char close = object ? '}' : ']';
  if (p->s[p->i] == close) {
    ++p->i;
    return v;
  }
  for (;;) {
    char *key = NULL;
    skip_ws(p);
    if (object) {
      key = parse_string(p);
      if (!key) {
        json_free(v);
        return NULL;
      }
      skip_ws(p);
      if (p->s[p->i] != ':') {
        free(key);
        json_free(v);
        fail(p, "expected ':'");
        return NULL;
      }
      ++p->i;
    }
    json_value *item = parse_value(p, depth + 1);
    if (!item || !push(v, item, key)) {
      free(key);
      json_free(item);
      json_free(v);
      fail(p, "out of memory");
      return NULL;
    }
    skip_ws(p);
    if (p->s[p->i] == ',') {
      ++p->i;
      continue;
    }
    if (p->s[p->i] == close) {
      ++p->i;
      return v;
    }
    json_free(v);
    fail(p, object ? "expected ',' or '}'" : "expected ',' or ']'");
    return NULL;
  }
}

static json_value *parse_value(parser *p, int depth)
{
  if (depth > 64) {
    fail(p, "nested too deep");
    return NULL;
  }
  skip_ws(p);
  const char *s = p->s + p->i;
  json_value *v = NULL;
  if (*s == '{' || *s == '[') {
    return parse_container(p, depth, *s == '{');
  }
  if (*s == '"') {
    char *str = parse_string(p);
    if (!str) {
      return NULL;
    }
    v = new_value(JSON_STRING);
    if (!v) {
      free(str);
      fail(p, "out of memory");
      return NULL;
    }
    v->string = str;
    return v;
  }
  if (!strncmp(s, "true", 4) || !strncmp(s, "false", 5)) {
    v = new_value(JSON_BOOL);
    if (v) {
      v->number = (*s == 't');
    }
    p->i += (*s == 't') ? 4 : 5;
    return v;
  }
  if (!strncmp(s, "null", 4)) {
    p->i += 4;
    return new_value(JSON_NULL);
  }
  char *end = NULL;
  double x = strtod(s, &end);
  if (end == s) {
    fail(p, "unexpected character");
    return NULL;
  }
  p->i += (size_t)(end - s);
  v = new_value(JSON_NUMBER);
  if (v) {
    v->number = x;
  }
  return v;
}

json_value *json_parse(const char *text, char *err, size_t err_len)
{
  parser p = {text, 0, err, err_len, 0};
  json_value *v = parse_value(&p, 0);
  if (v && !p.failed) {
    skip_ws(&p);
    if (p.s[p.i]) {
      fail(&p, "text after the value");
    }
  }
  if (p.failed) {
    json_free(v);
    return NULL;
  }
  return v;
}

json_value *json_parse_file(const char *path, char *err, size_t err_len)
{
  FILE *fh = fopen(path, "rb");
  if (!fh) {
    snprintf(err, err_len, "cannot open %s", path);
    return NULL;
  }
  fseek(fh, 0, SEEK_END);
  long n = ftell(fh);
  fseek(fh, 0, SEEK_SET);
  char *text = malloc((size_t)n + 1);
  if (!text || fread(text, 1, (size_t)n, fh) != (size_t)n) {
    fclose(fh);
    free(text);
    snprintf(err, err_len, "cannot read %s", path);
    return NULL;
  }
  fclose(fh);
  text[n] = '\0';
  char inner[200];
  json_value *v = json_parse(text, inner, sizeof(inner));
  free(text);
  if (!v) {
    snprintf(err, err_len, "%s: %s", path, inner);
  }
  return v;
}

void json_free(json_value *v)
{
  if (!v) {
    return;
  }
  for (size_t k = 0; k < v->n; ++k) {
    json_free(v->items[k]);
    if (v->keys) {
      free(v->keys[k]);
    }
  }
  free(v->items);
  free(v->keys);
  free(v->string);
  free(v);
}

const json_value *json_get(const json_value *obj, const char *key)
{
  if (!obj || obj->type != JSON_OBJECT) {
    return NULL;
  }
  for (size_t k = 0; k < obj->n; ++k) {
    if (!strcmp(obj->keys[k], key)) {
      return obj->items[k];
    }
  }
  return NULL;
}

const json_value *json_at(const json_value *arr, size_t i)
{
  if (!arr || arr->type != JSON_ARRAY || i >= arr->n) {
    return NULL;
  }
  return arr->items[i];
}

const json_value *json_path(const json_value *root, const char *dotted)
{
  char key[128];
  const json_value *v = root;
  while (v && *dotted) {
    size_t n = strcspn(dotted, ".");
    if (n >= sizeof(key)) {
      return NULL;
    }
    memcpy(key, dotted, n);
    key[n] = '\0';
    v = json_get(v, key);
    dotted += n + (dotted[n] == '.');
  }
  return v;
}
