// Redocly plugin: teaches the linter smiled's one document extension, so that it walks it
// like the rest of the document instead of treating it as opaque.
//
// `x-smiled-edge-responses` (root of proto/openapi.json) maps a status code to a Response:
// the answers the HTTP edge may give on ANY route before a handler runs (404, 405, 408,
// 414, 421, 431). They are not repeated in each operation; tests/openapi/check_openapi.py
// validates captured responses against them. Declaring the map's type here makes Redocly
// resolve its $refs (so those components count as used) and check their examples.
export default function smiledPlugin() {
  return {
    id: 'smiled',
    typeExtension: {
      oas3(types) {
        return {
          ...types,
          SmiledEdgeResponses: {
            properties: { description: { type: 'string' } },
            additionalProperties: 'Response',
          },
          Root: {
            ...types.Root,
            properties: { ...types.Root.properties, 'x-smiled-edge-responses': 'SmiledEdgeResponses' },
          },
        };
      },
    },
  };
}
